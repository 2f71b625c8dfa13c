"""The ED-Scorbot host's log files of a run, CSV with a header: the references it sent (SR file:
`m1..m4, elapsed_1, elapsed_2, exec_time`) and the encoder counters the arm reported (COUNT
file: `m1..m6, timestamp`). The arm's counters fall as the DSR rises: angle = (32768 − count) /
counts per degree."""

import numpy as np

from ..robot import joints as J

REFERENCE_COLUMNS = ("m1", "m2", "m3", "m4", "elapsed_1", "elapsed_2", "exec_time")
COUNTER_COLUMNS = ("m1", "m2", "m3", "m4", "m5", "m6", "timestamp")


def read_log(path, columns, what) -> np.ndarray:
    """The rows of the log file `path` (≥ 2 rows of numbers under the header `columns`), or a
    one-line error naming the file as a `what` file."""
    try:
        with open(path) as f:
            header = f.readline().strip().split(",")
            if tuple(header) != columns:
                raise ValueError(f"{path}: header {','.join(header)!r} is not a {what} file's "
                                 f"{','.join(columns)!r}; give the {what} file here")
            rows = [line.split(",") for line in f if line.strip()]
    except FileNotFoundError:
        raise ValueError(f"{what} file {str(path)!r} does not exist") from None
    try:
        data = np.array(rows, float)
    except ValueError:
        raise ValueError(f"{path}: a row is not {len(columns)} numbers; the file is damaged") from None
    if data.ndim != 2 or data.shape[1] != len(columns) or len(data) < 2:
        raise ValueError(f"{path}: needs at least 2 rows of {len(columns)} numbers, has {len(data)}")
    return data


def counts_to_deg(counts, joint: J.Joint) -> np.ndarray:
    """Encoder counts of `joint` as angles (deg), in the joint model's sign."""
    return (J.ENCODER_CENTRE - np.asarray(counts)) / joint.counts_per_deg
