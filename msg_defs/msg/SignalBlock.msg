# A block of uniformly sampled multi-channel signal (e.g. floor accelerations).
# Signals travel in blocks, never one message per sample.

# stamp = time of the first sample of this block:
#   stream start time + first_sample_index / sample_rate (exact, derived from the index).
# frame_id: vehicle body frame (REP 103: x forward, y left, z up), e.g. "base_link".
std_msgs/Header header

# Block counter of this stream, +1 per block, starting at 0.
uint64 sequence

# Index of this block's first sample counted from the start of the stream.
# A jump larger than the previous block's `samples` says exactly how many samples were lost.
uint64 first_sample_index

# Sample rate in Hz (finite, > 0).
float64 sample_rate

# Channel names "<point>.<axis>" (e.g. "3L.z", "hub.fz", "strut1:elongation"); unique.
string[] channels

# SI unit of each channel (e.g. "m/s^2", "N", "m"); same length as channels.
string[] units

# Number of samples (rows) in this block.
uint32 samples

# Sample-major values: data[i * len(channels) + j] is sample i of channel j, in units[j].
float64[] data

# True on the last block of a finite stream (end of a replay).
bool end_of_stream
