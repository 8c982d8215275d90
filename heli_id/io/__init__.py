"""Records (logged data), their loaders, and parameter files."""

from heli_id.io.record import Record
from heli_id.io.load import load_records
from heli_id.io.csv import parse_assignment
from heli_id.io.params import Parameter, ParameterSet, read_params, merge_params

__all__ = ["Record", "load_records", "parse_assignment", "Parameter", "ParameterSet",
           "read_params", "merge_params"]
