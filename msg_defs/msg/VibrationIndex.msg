# Vibration index VI = y^T W y of the active layout, y = per-subject a_w.
# Published once per second of data.

# stamp = data time of the end of the second rated (not wall-clock).
std_msgs/Header header

string layout_id
# cost matrix used, e.g. "equal", "patient", "two_crew", "equipment"
string cost_id
# vibration index, (m/s^2)^2
float64 vi

# per-subject entries, same order and length
string[] subject_ids
# a_w of each subject, m/s^2
float64[] aw
# diagonal cost of each subject in W (dimensionless)
float64[] cost

# subjects whose data did not reach the rater for this second (a silent or dead
# subject node): the VI is rated around them, with the a_w each had before; empty
# when the VI is complete
string[] missing_subject_ids
