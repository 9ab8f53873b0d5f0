"""Test helper: write MATLAB v7.3 files (HDF5) without MATLAB, for the readers' tests."""

import numpy as np


def write_mat73(path, variables: dict) -> None:
    """Write a MATLAB v7.3-style file (HDF5, 512-byte user block, column-major, cellstr refs)."""
    import h5py

    with h5py.File(path, "w", userblock_size=512) as f:
        refs = f.create_group("#refs#")
        k = 0
        for name, val in variables.items():
            if isinstance(val, list):  # cell array of strings, 1 x n
                rr = []
                for s in val:
                    d = refs.create_dataset(f"r{k}", data=np.array([[ord(c)] for c in s], dtype=np.uint16))
                    d.attrs["MATLAB_class"] = np.bytes_("char")
                    rr.append(d.ref)
                    k += 1
                ds = f.create_dataset(name, data=np.array(rr, dtype=h5py.ref_dtype).reshape(-1, 1))
                ds.attrs["MATLAB_class"] = np.bytes_("cell")
            else:
                ds = f.create_dataset(name, data=np.asarray(val, dtype=float).T)  # column-major on disk
                ds.attrs["MATLAB_class"] = np.bytes_("double")
    with open(path, "r+b") as fh:  # MATLAB's text header in the user block
        fh.write(b"MATLAB 7.3 MAT-file, Platform: GLNXA64, Created on: test HDF5 schema 1.00 .")
