"""I/O layer: file formats only. Reads and writes FRFs, arrays, dictionaries and tables.

It never imports the decoupling layer: results reach it as dictionaries
(``Decoupling.to_dict()``) and leave it as :class:`ResultFile` records.
"""

from ._atomic import atomic_path, check_output_path
from ._checks import check_input_file
from ._load import FORMATS, load, save
from ._records import read_time_record, sampling_frequency
from ._results import (
    RESULT_FORMAT,
    ResultFile,
    export_transforms,
    load_transforms,
    read_matrix_csv,
    read_result,
    transform_paths,
    write_result,
)
from ._tables import jsonable, restore_floats, write_csv_rows, write_json

__all__ = [
    "load",
    "save",
    "FORMATS",
    "export_transforms",
    "load_transforms",
    "read_matrix_csv",
    "transform_paths",
    "RESULT_FORMAT",
    "ResultFile",
    "read_result",
    "write_result",
    "read_time_record",
    "sampling_frequency",
    "write_csv_rows",
    "write_json",
    "jsonable",
    "restore_floats",
    "atomic_path",
    "check_output_path",
    "check_input_file",
]
