"""File formats of gyrocal (SPEC §6): session manifests, experiment logs, calibration files
and the binary calibration image for firmware.

Pure Python (numpy; pyarrow for fast CSV, Parquet and Arrow IPC; h5py for HDF5 logs); importable without the compiled extension.  Every
bad input is a :class:`FileFormatError` (a :class:`gyrocal.InvalidInputError`) whose message
is ``"FILE:LINE: problem"``.  Writes are atomic and never overwrite without ``force``.
"""
from ._inputs import describe_path, read_small_file
from .atomic import (AtomicFile, atomic_write_bytes, atomic_write_text, check_not_an_input,
                     check_writable)
from .calibration_file import CALIBRATION_SCHEMA, read_calibration_file, write_calibration_file
from .calibration_image import (CalibrationImage, CalibrationImageError, document_from_image,
                                image_from_document, pack_image, unpack_image)
from .errors import FileFormatError
from ._columnar import ArrowLogWriter, ParquetLogWriter
from ._csv import CsvLogWriter
from ._hdf5 import Hdf5LogWriter
from ._npz import NpzLogWriter
from .logs import (DEFAULT_CHUNK_ROWS, GYRO_COLUMNS, REQUIRED_COLUMNS, STANDARD_COLUMNS,
                   ColumnMap, Log, LogChunk, TableChunk, data_line, iter_log_chunks, iter_table,
                   open_log_writer, parse_columns_option, read_log, write_log)
from .manifest import (LOG_FORMATS, SESSION_SCHEMA, Manifest, ManifestExperiment, load_manifest,
                       log_format)
from .units import ANGLE_UNITS, RATE_UNITS, SI_UNITS, TIME_UNITS, Units, unit_factor

__all__ = [
    "FileFormatError", "Units", "SI_UNITS", "TIME_UNITS", "ANGLE_UNITS", "RATE_UNITS",
    "unit_factor",
    "SESSION_SCHEMA", "Manifest", "ManifestExperiment", "load_manifest", "log_format",
    "STANDARD_COLUMNS", "REQUIRED_COLUMNS", "GYRO_COLUMNS", "DEFAULT_CHUNK_ROWS",
    "Log", "LogChunk", "TableChunk", "read_log", "iter_log_chunks", "iter_table", "data_line",
    "open_log_writer", "write_log", "CsvLogWriter", "NpzLogWriter", "Hdf5LogWriter",
    "ParquetLogWriter", "ArrowLogWriter", "ColumnMap", "parse_columns_option", "LOG_FORMATS",
    "CALIBRATION_SCHEMA", "read_calibration_file", "write_calibration_file",
    "CalibrationImage", "CalibrationImageError", "pack_image", "unpack_image",
    "image_from_document", "document_from_image",
    "AtomicFile", "atomic_write_text", "atomic_write_bytes", "check_writable",
    "check_not_an_input", "describe_path", "read_small_file",
]
