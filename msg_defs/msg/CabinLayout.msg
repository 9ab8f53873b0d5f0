# The cabin layout in use: which subject sits on which attachment points.
# Published transient-local on /hems/active_layout and followed by every node.

# stamp = time the layout took effect (data time when replaying).
std_msgs/Header header

# Identifier of the layout, e.g. "L3" (candidate 3 of the demo cabin).
string layout_id

# One entry per subject, all three arrays the same length.
# subject_ids: unique id, e.g. "pilot1", "crew2", "patient", "equipment".
string[] subject_ids
# roles: "pilot" | "crew" | "patient" | "equipment" | user-defined role.
string[] roles
# locations: attachment points of that subject joined with "-", e.g. "1L", "3L-3R";
# for a patient the head end comes first.
string[] locations

# true: published by the vehicle node, the layout in effect from the stamp on;
# false: a request to change to this layout
bool effective
