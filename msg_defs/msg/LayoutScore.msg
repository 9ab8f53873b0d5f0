# Score of one candidate cabin layout (element of LayoutRanking).

string layout_id
# subjects and their attachment points (e.g. "3L-3R"), same order and length
string[] subject_ids
string[] locations
# vibration index VI = y^T W y, (m/s^2)^2
float64 vi
# VI / VI of the nominal plant's baseline layout (dimensionless)
float64 vi_normalized
# a_w of each subject, m/s^2, same order as subject_ids
float64[] aw
