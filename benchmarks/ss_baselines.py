"""The state-space baselines of benchmarks/run.py (case ``ss``): whole processes of the Python
subspace tools on the same data as ``heli-id fit ss``.

    python benchmarks/ss_baselines.py nfoursid RECORD.csv IN,IN OUT,OUT ORDER [T_START]
    python benchmarks/ss_baselines.py sippy RECORD.csv IN,IN OUT,OUT ORDER [T_START]
    python benchmarks/ss_baselines.py synthetic OUT.csv [N]

- nfoursid: ``NFourSID`` (N4SID, 10 block rows) then ``system_identification(rank=ORDER)``.
- sippy: SIPPY's (``sippy_unipi``) ``system_identification(y, u, 'N4SID',
  SS_fixed_order=ORDER)``, its default horizons f = p = 20.
- synthetic: a 2-input, 2-output, 4-state record (a damped pair ωn 1.5 rad/s, ζ 0.3 and two
  lags, −0.8 and −3 1/s, every input driving every mode), held random steps, 0.01 s, noise 2 %
  of each output; N samples (100 000 by default). Its poles: :data:`SYNTHETIC_POLES`.

Each prints one line: seconds of the identification alone, then the continuous poles found
(s = ln z / Ts) as ``re,im;re,im;…``.
"""

from __future__ import annotations

import os
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

TS = 0.01


def synthetic_system():
    A = np.array([[0.0, 1.0, 0, 0], [-2.25, -0.9, 0, 0], [0, 0, -0.8, 0], [0, 0, 0, -3.0]])
    B = np.array([[0.0, 0.0], [1.2, -0.4], [0.5, 0.9], [1.5, -1.0]])
    C = np.array([[1.0, 0, 0.6, 0], [0.3, 0, 0, 1.0]])
    return A, B, C


SYNTHETIC_POLES = np.linalg.eigvals(synthetic_system()[0])


def synthetic(path: str, N: int = 100_000, seed: int = 1) -> None:
    from heli_id.kinds.ss import zoh
    from heli_id.kinds.ss import subspace as sub
    from heli_id.io.csv import write_csv

    A, B, C = synthetic_system()
    rng = np.random.default_rng(seed)
    u = np.zeros((N, 2))
    for j in range(2):
        k = 0
        while k < N:
            span = int(rng.uniform(0.5, 3) / TS)
            u[k:k + span, j] = rng.uniform(-1, 1)
            k += span
    Ad, Bd = zoh(A, B, TS)
    y = sub.simulate(sub.Discrete(Ad, Bd, C, np.zeros((2, 2))), u)
    y = y + 0.02 * y.std(axis=0) * rng.standard_normal(y.shape)
    write_csv(path, {"t": np.arange(N) * TS, "u1": u[:, 0], "u2": u[:, 1], "y1": y[:, 0],
                     "y2": y[:, 1]}, {})


def _load(path, inputs, outputs, t_start):
    from baselines import load_csv

    d = load_csv(path)
    keep = d["t"] >= t_start
    u = np.column_stack([d[c][keep] for c in inputs])
    y = np.column_stack([d[c][keep] for c in outputs])
    return u, y, float(np.median(np.diff(d["t"])))


def _poles(A, Ts) -> str:
    s = np.log(np.linalg.eigvals(np.asarray(A, float)).astype(complex)) / Ts
    return ";".join(f"{p.real:.6g},{p.imag:.6g}" for p in s)


def run_nfoursid(path, inputs, outputs, order, t_start):
    import pandas as pd
    from nfoursid.nfoursid import NFourSID

    u, y, Ts = _load(path, inputs, outputs, t_start)
    df = pd.DataFrame(np.hstack([u, y]), columns=inputs + outputs)
    t0 = time.perf_counter()
    n4 = NFourSID(df, output_columns=outputs, input_columns=inputs, num_block_rows=10)
    n4.subspace_identification()
    ss, _ = n4.system_identification(rank=order)
    print(f"{time.perf_counter() - t0:.4f} {_poles(ss.a, Ts)}")


def run_sippy(path, inputs, outputs, order, t_start):
    from sippy_unipi import system_identification

    u, y, Ts = _load(path, inputs, outputs, t_start)
    t0 = time.perf_counter()
    m = system_identification(y.T, u.T, "N4SID", SS_fixed_order=order, tsample=Ts)
    print(f"{time.perf_counter() - t0:.4f} {_poles(m.A, Ts)}")


def main(argv):
    kind = argv[0]
    if kind == "synthetic":
        synthetic(argv[1], int(argv[2]) if len(argv) > 2 else 100_000)
        return
    path, inputs, outputs, order = argv[1], argv[2].split(","), argv[3].split(","), int(argv[4])
    t_start = float(argv[5]) if len(argv) > 5 else -np.inf
    {"nfoursid": run_nfoursid, "sippy": run_sippy}[kind](path, inputs, outputs, order, t_start)


if __name__ == "__main__":
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    main(sys.argv[1:])
