"""``fit ss`` end to end on arrays: subspace starts for every order of a range, each refined
(:mod:`heli_id.kinds.ss`), the order chosen by BIC of the refined fits (the singular values
and the start's simulation fit are reported beside it), the chosen model polished in its
canonical form with standard errors.

BIC = N·ln(SSR/N) + p·ln N over all N output samples, p the canonical form's dimension
n(m + l) + [lm] + [nl] + x₀'s and offsets: the free parameters a minimal model really has.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field

import numpy as np

from heli_id.solvers.metrics import fit_percent_columns
from heli_id.kinds import ss
from heli_id.kinds.ss import structure as st
from heli_id.kinds.ss import subspace as sub
from heli_id.solvers.matfun import block_diag
from heli_id.solvers.result import FitResult, build_result


@dataclass(kw_only=True)
class OrderTrial:
    n: int
    singular_value: float
    start_fit: list[float]
    fit: list[float]
    bic: float
    status: str


@dataclass(kw_only=True)
class SSFit:
    model: ss.Model
    canon: ss.Canonical
    fit: FitResult
    poles: list[dict]                 # continuous time, with re_se/im_se
    poles_discrete: list[dict]        # as estimated when --time discrete, else the ZOH map
    gain: np.ndarray
    gain_se: np.ndarray
    yhat: list[np.ndarray]
    fit_percent: list[float]          # per output, over the records
    singular_values: np.ndarray
    trials: list[OrderTrial] = field(default_factory=list)
    status: str = ""
    decimation: int = 1               # of the subspace start
    structure: str = "coupled"        # or "per-output"
    shared: list[tuple[str, float, float]] = field(default_factory=list)   # (C entry, value, se)
    stderr_kind: dict = field(default_factory=dict)   # which errors (white or HAC), see polish
    why: str = ""                     # auto: why this structure (structure.py)
    weights: np.ndarray | None = None # per output, the residuals' 1/σ of the weighted fit


def _bic(r: np.ndarray, p: int) -> float:
    n = r.size
    return float(n * np.log(max(float(r @ r), 1e-300) / n) + p * np.log(n))


def dimension(S: ss.Setup, nrec: int) -> int:
    return (S.n * (S.m + S.l) + (S.l * S.m if S.direct else 0) + (S.n * S.l if S.pem else 0)
            + (S.n * nrec if S.x0 else 0) + (S.l if S.offset else 0))


def records_fit(records, yhat) -> list[float]:
    """Fit % per output over the records together, each record's deviation from its own
    mean."""
    r = np.vstack([y - yh for (_, y), yh in zip(records, yhat)])
    d = np.vstack([y - y.mean(axis=0) for _, y in records])
    return fit_percent_columns(r, d).tolist()


#: glibc's malloc: blocks above this size are mapped from the system one by one, and freed
#: heap beyond the trim size is given back; both raised for a fit (:func:`keep_heap`)
HEAP_MMAP_BYTES = 64 << 20
HEAP_TRIM_BYTES = 256 << 20
_heap_kept: list = []


def keep_heap() -> None:
    """Once per process (Linux): every iteration of a refinement allocates the same
    megabyte-sized temporaries (the Jacobian, the sensitivities); by default glibc maps each
    from the system afresh and gives it back when freed, and the page faults of touching it
    again cost as much as the arithmetic (the 2-DOF pitch log: 100 000 faults, 0.3 s of
    system time, against 10 000). Raised thresholds keep up to HEAP_TRIM_BYTES of freed heap
    for reuse. Elsewhere, or without glibc's mallopt, nothing changes."""
    if _heap_kept:
        return
    _heap_kept.append(True)
    if not sys.platform.startswith("linux"):
        return
    import ctypes

    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):
        return
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    mallopt(-3, HEAP_MMAP_BYTES)          # M_MMAP_THRESHOLD (malloc.h)
    mallopt(-1, HEAP_TRIM_BYTES)          # M_TRIM_THRESHOLD


def _single_thread():
    """Small matrices run fastest on one BLAS thread (on a shared machine, OpenBLAS's
    threads slow a QR of the Jacobian ten-fold): limited for the fit, by threadpoolctl when it
    is there, else through the loaded OpenBLAS libraries' own setters."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:                       # pragma: no cover - optional
        return _OpenBLASOneThread()
    return threadpool_limits(1)


class _OpenBLASOneThread:
    """One OpenBLAS thread inside the ``with``, the previous count restored after (Linux:
    the libraries found in /proc/self/maps; elsewhere nothing changes)."""

    NAMES = ("scipy_openblas_{}_num_threads64_", "scipy_openblas_{}_num_threads",
             "openblas_{}_num_threads64_", "openblas_{}_num_threads")

    def __enter__(self):
        import ctypes

        self.saved = []
        try:
            with open("/proc/self/maps") as fh:
                paths = {ln.split()[-1] for ln in fh if "openblas" in ln.lower()}
        except OSError:
            paths = set()
        for path in sorted(paths):
            try:
                lib = ctypes.CDLL(path)
            except OSError:
                continue
            for name in self.NAMES:
                get, put = (getattr(lib, name.format(k), None) for k in ("get", "set"))
                if get is not None and put is not None:
                    self.saved.append((put, int(get())))
                    put(1)
                    break
        return self

    def __exit__(self, *exc):
        for put, n in self.saved:
            put(n)
        return False


STRUCTURES = ("auto", "coupled", "per-output")


def fit_ss(records, orders, *, names_in, names_out, units, max_iter: int = 200,
           structure: str = "auto", **setup) -> SSFit:
    """``records``: [(u N×m, y N×l)] (delays applied); ``orders``: the orders to try;
    ``setup``: the :class:`heli_id.kinds.ss.Setup` fields but ``n``; ``units``:
    ``(input units, output units)``; ``structure``: ``coupled`` (modes shared by the
    outputs, as ``ssest``'s full form: :func:`fit_coupled`), ``per-output`` (each output its
    own modes, driven by every input: :func:`fit_per_output`) or ``auto``: the coupled model
    refined from the per-output one where the record determines a shared mode on each of its
    halves (:mod:`heli_id.kinds.ss.structure`), else per-output."""
    if structure not in STRUCTURES:
        raise ValueError(f"structure {structure!r}: one of {', '.join(STRUCTURES)}")
    keep_heap()
    with _single_thread():
        m, l = records[0][0].shape[1], records[0][1].shape[1]
        setup = dict(setup, m=m, l=l)
        args = (records, orders, names_in, names_out, units, max_iter, setup)
        return st.on_a_prefix(st.choose, args, structure, FITS)


def fit_coupled(records, orders, names_in, names_out, units, max_iter, setup,
                extra=(), more: bool = True, starts=None) -> SSFit:
    """The order is the one of the lowest BIC among the subspace starts (and ``extra``: the
    per-output fit, a block-diagonal start of its order); that start is refined
    (:func:`refined`; ``more``: the other weightings' starts where it does not converge),
    then polished with its errors. ``starts``: :func:`starts_for`'s, when made already."""
    model, status, sv, trials, q = refined(records, orders, setup, max_iter, extra, more,
                                           starts)
    w = output_weights(model, records)            # once more, from the refined residuals
    out = polish(model, records, sv, trials, names_in, names_out, units, status, w)
    out.decimation = q
    mark_chosen(trials, out)
    return out


def refined(records, orders, setup, max_iter, extra=(), more: bool = True, starts=None):
    """The subspace starts of every order, the one of the lowest BIC refined; or, given, the
    ``extra`` starts of that order instead (the per-output model, whose blocks already hold
    each output's own oscillation); where that refinement does not converge, the CVA and
    N4SID starts of the order too, the lowest cost kept. Returns (model, refinement
    status, singular values, trials, decimation of the start)."""
    q, sv, starts = starts or starts_for(records, orders, setup)
    trials, best = [], None
    for n, (model, fits) in starts.items():
        S = model.setup
        bic = _bic(ss.residuals(model, records), dimension(S, len(records)))
        trials.append(OrderTrial(n=n, singular_value=float(sv[n - 1]) if n <= sv.size
                                 else float("nan"), start_fit=fits, fit=fits, bic=bic,
                                 status="start"))
        if np.isfinite(bic) and (best is None or bic < best[0]):
            best = (bic, model)
    if best is None:
        raise ValueError("no order gave a model that simulates the records")
    w = output_weights(best[1], records)
    n = best[1].setup.n
    cands = [ss.Model(setup=best[1].setup, A=e.A, B=e.B, C=e.C, D=e.D, K=e.K, x0=e.x0,
                      offset=e.offset) for e in extra if e.setup.n == n]
    cands = cands or [best[1]]
    out = _refine_best(cands, records, max_iter, w)
    if more and not extra and (out is None or out[2] != "converged"):   # CVA, N4SID
        others = [got[3][n][0] for got in (_starts_at(records, [n], setup, q, k)
                                         for k in sub.WEIGHTINGS[1:])
                if got is not None and n in got[3]]
        again = _refine_best(others, records, max_iter, w)
        if again is not None and (out is None or again[0] < out[0]):
            out = again
    if out is None:
        raise ValueError("no start of the chosen order refines to a model that simulates")
    return out[1], out[2], sv, trials, q


def _refine_best(starts, records, max_iter, w):
    """(weighted cost, model, status) of the best refined start, or None; a converged one
    ends the search."""
    out = None
    for start in starts:
        try:
            model, status = refine(start, records, max_iter, w)
        except (np.linalg.LinAlgError, ValueError):
            continue
        r = ss.residuals(model, records, w)
        cost = float(r @ r) if np.all(np.isfinite(r)) else np.inf
        if out is None or cost < out[0]:
            out = (cost, model, status)
        if status == "converged":
            break
    return out


def mark_chosen(trials, out: SSFit) -> None:
    """The chosen order's row of the orders table carries the polished fit."""
    for t in trials:
        if t.n == out.model.setup.n:
            t.fit, t.status = list(out.fit_percent), out.status


def split_order(n: int, gains: list[float]) -> list[int]:
    """n states over the outputs as evenly as they go; the odd ones to the outputs whose
    fit gains most from one more (``gains``: ln SSR drop per output)."""
    l = len(gains)
    base, extra = divmod(n, l)
    ks = [base] * l
    for i in np.argsort(gains)[::-1][:extra]:
        ks[int(i)] += 1
    return ks


def fit_per_output(records, orders, names_in, names_out, units, max_iter, setup) -> SSFit:
    """Each output's model from every input (a MISO model per output, as a MATLAB user fits
    them one by one), the n states split evenly over the outputs (:func:`split_order`), then
    polished jointly as one block-diagonal model (its covariance the joint one). A mode is
    seen by its own output only: a helicopter's pitch does not integrate its yaw angle, as a
    coupled fit on a log where both drift lets it (`--structure coupled` shares modes)."""
    l = setup["l"]
    orders = [n for n in orders if n >= l] or orders
    if min(orders) < l:
        raise ValueError(f"order {max(orders)} is below the number of outputs ({l}): the "
                         "per-output structure gives every output a state of its own "
                         "(--structure coupled shares them)")
    ks_needed = sorted({n // l + e for n in orders for e in (0, 1) if e == 0 or n % l})
    single = dict(setup, l=1)
    per: list[dict] = [{} for _ in range(l)]       # per[i][k]: (model, status, fit %)
    for i in range(l):
        recs = [(u, y[:, [i]]) for u, y in records]
        for k in ks_needed:
            try:
                m, status, *_ = refined(recs, [k], single, max_iter)
            except (ValueError, np.linalg.LinAlgError):
                continue
            per[i][k] = (m, status, records_fit(recs, ss.predict(m, recs))[0])
    sv = _singular_values(records, max(orders), setup)
    trials, best = [], None
    for n in orders:
        base = n // l
        if any(base not in p or (n % l and base + 1 not in p) for p in per):
            continue
        # ln SSR drop per output of one more state (ln (1 − fit)² up to a constant)
        gains = [st.cost_of([p[base][2]]) - st.cost_of([p[base + 1][2]]) if n % l else 0.0
                 for p in per]
        ks = split_order(n, gains)
        parts = [per[i][k] for i, k in enumerate(ks)]
        model = block_model([p[0] for p in parts], ss.Setup(n=n, **setup))
        fits = [p[2] for p in parts]
        bic = _bic_per_output(records, model)
        trials.append(OrderTrial(n=n, singular_value=float(sv[n - 1]) if n <= sv.size
                                 else float("nan"), start_fit=fits, fit=fits, bic=bic,
                                 status="/".join(p[1] for p in parts)))
        if np.isfinite(bic) and (best is None or bic < best[0]):
            best = (bic, model, parts)
    if best is None:
        raise ValueError("no order gave a model that simulates the records")
    _, model, parts = best
    status = next((p[1] for p in parts if p[1] != "converged"), "converged")
    w = output_weights(model, records)
    model, canon = own_form(model, [p[0] for p in parts])
    out = polish(model, records, sv, trials, names_in, names_out, units, status, w, own=True,
                 canon=canon)
    out.structure = "per-output"
    mark_chosen(trials, out)
    return out


def _bic_per_output(records, model: ss.Model) -> float:
    """Σ over outputs of N·ln(SSR_i/N) (each its own noise level) + p·ln(N·l)."""
    r = np.vstack([y - yh for (_, y), yh in zip(records, ss.predict(model, records))])
    N, l = r.shape
    S = model.setup
    p = (S.n * (1 + S.m) + (S.l * S.m if S.direct else 0) + (S.n * S.l if S.pem else 0)
         + (S.n * len(records) if S.x0 else 0) + (S.l if S.offset else 0))
    ssr = np.maximum(np.sum(r ** 2, axis=0), 1e-300)
    return float(np.sum(N * np.log(ssr / N)) + p * np.log(N * l))


def own_form(model: ss.Model, parts: list[ss.Model]):
    """The per-output model in the canonical form, each output's part brought there on its
    own (its blocks seen by that output): (model, form). Brought there jointly, two outputs'
    equal poles (an integrator in each) would leave the form's subspaces undetermined; where
    a part does not go, the joint model and no form (polish finds it)."""
    try:
        done = [ss.to_modal(m) for m in parts]
    except np.linalg.LinAlgError:
        return model, None
    blocks = [(size, i) for i, (_, c) in enumerate(done) for size, _ in c.blocks]
    joined = block_model([m for m, _ in done], model.setup)
    # the blocks slowest first, as to_modal orders them (the states' names follow)
    starts = np.cumsum([0] + [size for size, _ in blocks])
    slowest = [np.min(np.abs(np.linalg.eigvals(joined.A[a:a + size, a:a + size])))
               for a, (size, _) in zip(starts, blocks)]
    order = sorted(range(len(blocks)), key=lambda b: slowest[b])
    idx = np.concatenate([np.arange(starts[b], starts[b] + blocks[b][0]) for b in order])
    m = joined
    joined = ss.Model(setup=m.setup, A=m.A[np.ix_(idx, idx)], B=m.B[idx], C=m.C[:, idx],
                      D=m.D, K=None if m.K is None else m.K[idx], x0=[x[idx] for x in m.x0],
                      offset=m.offset)
    return joined, ss.Canonical(tuple(blocks[b] for b in order), own=True)


def block_model(models: list[ss.Model], S: ss.Setup) -> ss.Model:
    """One model from per-output ones: A, B, C (and K) stacked block-diagonally, x0 joined,
    the offsets side by side."""
    K = block_diag(*[m.K for m in models]) if S.pem else None
    x0 = [np.concatenate(xs) for xs in zip(*[m.x0 for m in models])]
    return ss.Model(setup=S, A=block_diag(*[m.A for m in models]),
                    B=np.vstack([m.B for m in models]),
                    C=block_diag(*[m.C for m in models]),
                    D=np.vstack([m.D for m in models]), K=K, x0=x0,
                    offset=np.concatenate([m.offset for m in models]))


def _singular_values(records, n_max: int, setup) -> np.ndarray:
    """The joint record's subspace singular values (reported beside the order chosen)."""
    shortest = min(u.shape[0] for u, _ in records)
    try:
        return np.asarray(sub.observability_basis(
            records, sub.horizon(n_max, setup["l"], shortest))[1])
    except (ValueError, np.linalg.LinAlgError):
        return np.zeros(0)


def output_weights(model: ss.Model, records) -> np.ndarray:
    """1/RMS of each output's residual (the noise level the weighted fit assumes)."""
    r = np.vstack([y - yh for (_, y), yh in zip(records, ss.predict(model, records))])
    rms = np.sqrt(np.mean(r ** 2, axis=0))
    return 1.0 / np.where(rms > 0, rms, 1.0)


def refine(model: ss.Model, records, max_iter: int, weights=None):
    """The start refined by output or prediction error. In the full parameterisation first
    (every entry free: the minimum-norm step does not move along the similarity transforms,
    the data-driven local parameterisation of ``ssest``); its optimum is kept when it
    converged and is stable (a pole's growth over the record under 1 %, integrators
    allowed) or stability is not asked. Else the canonical form (bounded, well conditioned:
    :mod:`heli_id.kinds.ss.canonical`) carries on from the full form's stable point, and
    from the start; the lowest cost of them."""
    S = model.setup
    cands, starts = [], [model]

    def keep(m, lm):
        if lm.status != "stalled" and np.all(np.isfinite(lm.residual)):
            cands.append((float(lm.residual @ lm.residual), m, lm.status))
    try:
        fm, lm = ss.refine_full(model, records, min(max_iter, FULL_ITER), weights, crawl=True)
        if not S.stable or _stable(fm, records):
            if lm.status == "converged":
                return fm, lm.status
            keep(fm, lm)
            starts.insert(0, fm)
    except (np.linalg.LinAlgError, ValueError):
        pass
    for start in starts:
        try:
            cm, _, lm = ss.refine_canonical(start, records, max_iter, weights, crawl=True)
        except (np.linalg.LinAlgError, ValueError):
            continue
        keep(cm, lm)
        if lm.status == "converged":
            break
    if not cands:
        fm, lm = ss.refine_full(model, records, max_iter, weights)
        return fm, lm.status
    best = min(cands, key=lambda c: c[0])
    return best[1], best[2]


FULL_ITER = 30      # the full form's iterations before the bounded canonical form is tried
POLISH_ITER = 60    # the canonical form's polish of a refined model (a few when it converged)


def _stable(model: ss.Model, records) -> bool:
    S = model.setup
    T = max(u.shape[0] for u, _ in records) * S.Ts
    lam = model.poles()
    if not np.all(np.isfinite(lam)):
        return False
    if S.continuous:
        return bool(np.all(lam.real * T < 0.01))
    return bool(np.all(np.log(np.maximum(np.abs(lam), 1e-300)) * T / S.Ts < 0.01))


def _decimate(x: np.ndarray, q: int) -> np.ndarray:
    """Zero-phase Hann-window low pass (2q+1 taps, ends padded with the end values), then
    every q-th sample."""
    if q == 1:
        return x
    w = np.hanning(2 * q + 3)[1:-1]
    w /= w.sum()
    pad = np.vstack([np.repeat(x[:1], q, 0), x, np.repeat(x[-1:], q, 0)])
    out = np.column_stack([np.convolve(pad[:, j], w, mode="same") for j in range(x.shape[1])])
    return out[q:-q][::q]


def starts_for(records, orders, setup):
    """Subspace starts of every order, from the decimation (1, 2, 5, 10, 20: at least 300
    samples left) whose start of the largest order simulates the full-rate records best:
    a 100 Hz log shows a rig's slow modes to a subspace horizon of a few samples hardly at
    all (PO-MOESP; the other weightings are further starts, :func:`refined`). Returns
    (decimation, singular values, {n: (start model, start fit per output)})."""
    shortest = min(u.shape[0] for u, _ in records)
    qs = [q for q in (1, 2, 5, 10, 20) if shortest // q >= 300] or [1]
    best = None
    for q in qs:
        got = _starts_at(records, orders, setup, q, "moesp")
        if got is not None and (best is None or got[0] > best[0]):
            best = got
    if best is None:
        raise ValueError("the subspace start failed at every decimation")
    return best[1], best[2], best[3]


def _starts_at(records, orders, setup, q: int, weighting: str):
    """(score, q, singular values, starts) of one decimation and weighting, or None."""
    shortest = min(u.shape[0] for u, _ in records)
    dec = [(_decimate(u, q), _decimate(y, q)) for u, y in records]
    i = sub.horizon(max(orders), setup["l"], shortest // q)
    try:
        basis = sub.observability_basis(dec, i, weighting)
    except (ValueError, np.linalg.LinAlgError):
        return None
    got = {}
    for n in orders:
        model = _start_at_rate(basis, n, q, records, setup)
        if model is not None:
            got[n] = (model, records_fit(records, ss.predict(model, records)))
    if max(orders) not in got:
        return None
    score = float(np.nanmean(got[max(orders)][1]))
    return (score if np.isfinite(score) else -np.inf), q, basis[1], got


def _start_at_rate(basis, n, q, records, setup) -> ss.Model | None:
    """A, C of order n from the decimated basis, brought to the full rate (through the
    continuous model), B, D, x0, offset by least squares at the full rate."""
    S = ss.Setup(n=n, **{k: v for k, v in setup.items()})
    U, s = basis
    if n > U.shape[1]:
        return None
    A, C = sub.ac_from_basis(U, s, n, S.l)
    if q > 1:
        Ac, _ = ss.d2c(A, np.zeros((n, 1)), q * S.Ts)
        A = ss.expm(Ac * S.Ts)
    if not np.all(np.isfinite(A)):
        return None
    B, D, x0s, off = sub.fit_bdx0(A, C, records, m=S.m, x0=S.x0, offset=S.offset,
                                  direct=S.direct)
    start = sub.SubspaceModel(sub.Discrete(A, B, C, D), x0s, off, s, np.zeros(S.l))
    return ss.start_model(S, records, start)


def polish(model: ss.Model, records, sv, trials, names_in, names_out, units, status,
           weights=None, own: bool = False, iters: int | None = None,
           canon: ss.Canonical | None = None) -> SSFit:
    """The canonical form's optimum, its covariance, poles and gains with their errors
    (``weights``: per output, 1/σ: the covariance is then that of the weighted fit;
    ``own``: the per-output structure; ``canon``: the form ``model`` is in already)."""
    S = model.setup
    nrec = len(records)
    cm, canon, lm = ss.refine_canonical(model, records, iters or POLISH_ITER, weights, own=own,
                                        canon=canon)
    names = ss.canonical_names(S, canon, nrec, names_in, names_out)
    p_units = canonical_units(S, canon, nrec, *units)
    fit = ss.covariance_of(build_result, names, p_units, lm.x, lm.residual, lm.jacobian,
                           "state space, " + ("prediction" if S.pem else "output") + " error")
    fit, kind = robust_errors(fit, records, S.l)
    poles = ss.pole_errors(S, canon, cm, fit.covariance)
    gain = ss.static_gain(cm)
    gse = ss.gain_covariance(S, canon, lm.x, fit.covariance, nrec)
    yhat = ss.predict(cm, records)
    return SSFit(model=cm, canon=canon, fit=fit, poles=ss.continuous_poles(S, poles),
                 poles_discrete=poles if not S.continuous else discrete_map(S, poles),
                 gain=gain, gain_se=gse, yhat=yhat, fit_percent=records_fit(records, yhat),
                 singular_values=np.asarray(sv), trials=trials,
                 status=status if status != "converged" else lm.status, stderr_kind=kind,
                 weights=None if weights is None else np.asarray(weights, float))


def robust_errors(fit: FitResult, records, l: int):
    """The stderr policy of the simulation fits (:func:`heli_id.solvers.uncertainty.
    coloured_residual_errors`), for output and prediction error alike: residuals (simulation
    or one-step prediction errors) that fail the whiteness test in any output get the
    Newey-West sandwich over their correlation length, each record a segment, the outputs of
    one sample one step."""
    from heli_id.solvers.residuals import autocorrelation_test
    from heli_id.solvers.uncertainty import coloured_residual_errors

    r = np.asarray(fit.residuals).reshape(-1, l)
    white = all(autocorrelation_test(r[:, a])["white"] for a in range(l))
    return coloured_residual_errors(fit, white, segments=[u.shape[0] * l for u, _ in records],
                                    rows_per_step=l)


def discrete_map(S: ss.Setup, poles: list[dict]) -> list[dict]:
    out = []
    for p in poles:
        z = np.exp(complex(p["re"], p["im"]) * S.Ts)
        out.append({"re": float(z.real), "im": float(z.imag)})
    return out


def unit_ratio(a: str, b: str) -> str:
    a = a or "1"
    if not b or b == "1" or b == a:
        return "1" if b == a else a
    return f"{a}/{b}" if "/" not in b else f"{a}/({b})"


def canonical_units(S: ss.Setup, canon: ss.Canonical, nrec: int, u_units, y_units) -> list[str]:
    """Units of the canonical parameters: a block's first state carries the unit of its
    reference output, a pair's second that unit per second (continuous: its rate)."""
    per_state, out = [], []
    for size, r in canon.blocks:
        y = y_units[r] or "1"
        rate = (f"{y}/s" if y != "1" else "1/s") if S.continuous else y
        per_state += [y_units[r]] if size == 1 else [y_units[r], rate]
        if not S.continuous:
            out += ["1"] * size
        else:
            out += ["1/s"] if size == 1 else ["1/s^2", "1/s"]
    tail = "/s" if S.continuous else ""
    out += [unit_ratio(per_state[i], u_units[j]) + tail for i in range(S.n) for j in range(S.m)]
    fixed = ss.fixed_c(canon, S.l, S.n)
    out += [unit_ratio(y_units[a], per_state[j]) for a in range(S.l) for j in range(S.n)
            if not fixed[a, j]]
    if S.direct:
        out += [unit_ratio(y_units[a], u_units[j]) for a in range(S.l) for j in range(S.m)]
    if S.pem:
        out += [unit_ratio(per_state[i], y_units[a]) for i in range(S.n) for a in range(S.l)]
    if S.x0:
        out += [per_state[i] or "1" for _ in range(nrec) for i in range(S.n)]
    if S.offset:
        out += [y or "1" for y in y_units]
    return out


#: the fits :mod:`heli_id.kinds.ss.structure` chooses among
FITS = st.Fits(fit_per_output=fit_per_output, fit_coupled=fit_coupled, polish=polish,
               output_weights=output_weights, starts_for=starts_for, mark_chosen=mark_chosen)
