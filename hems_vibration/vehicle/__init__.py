"""Vehicle models: the documented demo helicopter, users' model files, sources, flight data.

- :mod:`~hems_vibration.vehicle.frame_fe`: small 3-D frame finite-element models;
- :mod:`~hems_vibration.vehicle.demo_helicopter`: the demo helicopter FE model and its ROM;
- :mod:`~hems_vibration.vehicle.modified`: the same helicopter with strut absorbers;
- :mod:`~hems_vibration.vehicle.model_files`: save/load ROMs (.npz + YAML), MATLAB and modal data;
- :mod:`~hems_vibration.vehicle.sources`: hub loads at rotor harmonics, forward/inverse strut maps;
- :mod:`~hems_vibration.vehicle.flight_test`: flight-test CSV/.mat/HDF5 -> SignalBlock bags;
- :mod:`~hems_vibration.vehicle.synthetic`: synthetic flight-test data for a documented profile.

Submodules are imported on use (``from hems_vibration.vehicle.demo_helicopter import ...``).
"""
