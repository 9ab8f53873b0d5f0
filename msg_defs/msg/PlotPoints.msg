# The plottable points (decimated waveforms, running metrics) one node made from one
# rated or published block, for all its series at once. Readers that record or serve
# the series (the graph's MCAP log) write them out as one geometry_msgs/Vector3Stamped
# per point on each series' own topic: the series' points travel in one message per
# block instead of one per point.

# stamp = data time of the first point carried (0 without points); frame_id unused.
std_msgs/Header header

# Fully qualified topic of each series (e.g. "/hems/subjects/pilot1/plot/accel").
string[] topics

# Frame of each series' points (the frame_id of the block they came from).
string[] frame_ids

# Number of points of each series; the points below follow series by series.
uint32[] counts

# Data time of each point (the time of its sample), ns since the epoch.
int64[] stamps_ns

# x, y, z of each point (3 values per point, in the series' unit, m/s^2;
# NaN: an axis the series does not have).
float64[] xyz
