"""Reading and writing other programs' files (LAMMPS data files and rigid-ID atomfiles)."""
from .lammps_data import (LammpsData, LammpsDataError, model_to_data, parse_lammps_data, read_lammps_data,
                          read_rigid_ids, write_lammps_data, write_rigid_ids)

__all__ = ["LammpsData", "LammpsDataError", "parse_lammps_data", "read_lammps_data", "write_lammps_data",
           "model_to_data", "read_rigid_ids", "write_rigid_ids"]
