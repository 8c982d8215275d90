"""Records (logged data), their loaders, and parameter files."""

from heli_id.io.records import Record, load_records, parse_assignment
from heli_id.io.params import Parameter, ParameterSet, read_params, merge_params

__all__ = ["Record", "load_records", "parse_assignment", "Parameter", "ParameterSet",
           "read_params", "merge_params"]
