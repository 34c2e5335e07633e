"""Shared dataset options for every command that takes a dataset: the format (auto-detected) and,
for other labs' CSV files, column names and subject/trial patterns (docs/data-format.md)."""
from __future__ import annotations


def add_format_arg(parser) -> None:
    parser.add_argument("--format", choices=("native", "uci", "csv", "c3d"), default=None,
                        help="dataset format (default: detected from PATH)")
    parser.add_argument("--columns", metavar="MAP",
                        help="CSV column mapping TARGET=SOURCE,... for names gaitcast does not recognise, "
                             "e.g. knee=KneeFlex,BF=HAM,GM=GAS (skip=NAME ignores a column)")
    parser.add_argument("--subject-from", metavar="REGEX",
                        help="CSV: the subject from each file name (first group), e.g. 'S(\\d+)'")
    parser.add_argument("--trial-from", metavar="REGEX",
                        help="CSV: the trial from each file name (first group), e.g. '_(walk\\d+)'")


def dataset_options(args) -> dict:
    """load_dataset keyword arguments from the parsed options."""
    return {"format": getattr(args, "format", None), "columns": getattr(args, "columns", None),
            "subject_from": getattr(args, "subject_from", None), "trial_from": getattr(args, "trial_from", None)}
