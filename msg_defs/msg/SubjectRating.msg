# ISO 2631-1 rating of one subject's rating-point acceleration.

# stamp = data time of the end of the rated exposure (not wall-clock).
std_msgs/Header header

string subject_id
# "pilot" | "crew" | "patient" | "equipment" | user-defined role
string role
# attachment points, e.g. "3L-3R"
string location
# frequency weighting applied: "Wk", "Wd", "Wj", ..., or "band" (0.4-100 Hz band limits only)
string weighting
# posture (direction) factor k applied (dimensionless)
float64 k_factor

# exposure time rated so far, s (declared gaps excluded)
float64 exposure_s
# frequency-weighted rms acceleration over the exposure, m/s^2 (includes k)
float64 aw
# latest running rms, tau = 1 s (ISO 2631-1 Eq. 3, exponential), m/s^2
float64 running_rms
# maximum transient vibration value = max running rms so far, m/s^2
float64 mtvv
# vibration dose value, m/s^1.75
float64 vdv
# peak / rms of the weighted signal (dimensionless)
float64 crest_factor
# daily exposure A(8) of a day of T = daily_exposure_h (graph parameter, default 8 h) at this aw:
# aw * sqrt(T / 8 h), m/s^2; NaN for a subject that is not a person (no exposure verdict)
float64 a8
# ISO 2631-1 Annex C comfort labels whose band holds aw, joined with "; "
string comfort

# data time lost from sample 0 of the stream up to the end of this exposure (gaps,
# dropped or leading blocks), s; not part of exposure_s
float64 lost_s
# false during the rater's start-up (the first second of data, whose mean starts the
# weighting filters): the values are provisional and will still be revised
bool settled
