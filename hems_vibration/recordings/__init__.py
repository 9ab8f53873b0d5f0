"""Recorded vibration data in: one reader per file format, shared by ``rate`` and ``import``.

- :mod:`~hems_vibration.recordings.record`: the :class:`~hems_vibration.recordings.record.Recording`
  every reader returns (channels x samples in the file's units), units, channel selection
  and the time base (time column, sample-rate attribute or a given rate; conflicts are errors).
- :mod:`~hems_vibration.recordings.csv_text`: CSV / delimited text, read in chunks (bounded memory).
- :mod:`~hems_vibration.recordings.hdf5`: HDF5, one dataset per channel.
- :mod:`~hems_vibration.recordings.matlab`: MATLAB .mat v5/v7 and v7.3.
- :mod:`~hems_vibration.recordings.bag`: a rosbag2 topic of SignalBlock messages.
- :mod:`~hems_vibration.recordings.read`: the entry point, :func:`~hems_vibration.recordings.read.read_recording`,
  which picks the reader from the file's content (HDF5 / MATLAB / MCAP signatures) before its extension.
"""
