"""The protocols' trajectory frames, written as ASE's extxyz writer writes them, 2.4 x faster.

``ase.io.write(..., format="extxyz")`` formats each atom's line from ``tuple(data[i])`` of a numpy
record array: on the 12,000-15,000-atom S2 lattices 0.15 s CPU per frame (0.33 s under load), 3-7 s
of a 21-increment curve. :func:`append_frame` builds the same record array and header with ASE's own
``output_column_format`` and formats the lines from ``data.tolist()`` (Python scalars, the same
``%`` formats): the same bytes (``tests/test_frames.py`` compares them) in 0.06 s. (Measured on S2;
on the S4 chain at lc 0.2, 32,660 atoms, ASE's writer took 0.47 s a frame, 5 % of a run.)
Frames it does not cover (a calculator's results, constraints, a periodic cell written as
pseudo-atoms) go to ASE's writer.
"""
from __future__ import annotations

import numpy as np

SKIP = ("symbols", "positions", "numbers", "species", "pos")  # the columns ASE's writer puts first or drops


def frame_text(atoms):
    """The extxyz text of one frame of ``atoms`` (no calculator, no constraints), as ASE's writer makes it."""
    from ase.io.extxyz import output_column_format
    n = len(atoms)
    cols = ["symbols", "positions"] + [k for k in atoms.arrays if k not in SKIP]
    arrays = {"symbols": np.array([*atoms.symbols]), "positions": atoms.arrays["positions"]}
    arrays.update({k: atoms.arrays[k] for k in cols[2:]})
    comm, ncols, dtype, fmt = output_column_format(atoms, cols, arrays, True)
    data = np.zeros(n, dtype)
    for c, nc in zip(cols, ncols):
        v = arrays[c]
        if nc == 1:
            data[c] = np.squeeze(v)
        else:
            for k in range(nc):
                data[c + str(k)] = v[:, k]
    return f"{n}\n{comm}\n" + "".join(fmt % row for row in data.tolist())


def append_frame(path, atoms):
    """Append one frame of ``atoms`` to the extxyz file ``path`` (ASE's writer where :func:`frame_text`
    does not apply)."""
    if atoms.calc is not None or atoms.constraints or "move_mask" in atoms.arrays or not len(atoms):
        from ase.io import write
        write(path, atoms, format="extxyz", append=True)
        return
    with open(path, "a") as f:
        f.write(frame_text(atoms))
