# Candidate cabin layouts ranked by vibration index, best first.
# Published transient-local on /hems/layout_ranking.

# stamp = data time of the flight condition the ranking was computed for.
std_msgs/Header header

# plant the ranking is for: "nominal" or "modified" (with strut absorbers)
string plant_id
# cost matrix used, e.g. "equal"
string cost_id
# layout whose nominal-plant VI normalises vi_normalized
string baseline_layout_id
# best (lowest VI) first
LayoutScore[] layouts
