# The compiled kernels of the controllers (C++, sources in csrc/): their Python signatures.
# Every function reads the packed problem (fdata, idata) of `qp.pack_problem` in place and fills
# the output arrays it is handed; see `battery_adv_env.control.qp` for the layouts.
import numpy as np

def solve_mpc(
    fdata: np.ndarray,
    idata: np.ndarray,
    x0: np.ndarray,
    S: np.ndarray,
    tol: float,
    max_iter: int,
    polish: bool,
    trace: np.ndarray,
    opts: np.ndarray,
    buf: np.ndarray,
    general: bool,
) -> tuple[int, int, bool, float, float, float, float, float]: ...

class _WarmHandle: ...

def warm_state(
    fdata: np.ndarray,
    idata: np.ndarray,
    state_i: np.ndarray,
    state_f: np.ndarray,
    cache: np.ndarray,
) -> _WarmHandle: ...
def warm_solve(
    handle: _WarmHandle,
    x0: np.ndarray,
    S: np.ndarray,
    max_rounds: int,
    buf: np.ndarray,
    general: bool,
) -> tuple[int, int, float, float, float, float]: ...
def record_active_set(
    fdata: np.ndarray,
    idata: np.ndarray,
    u: np.ndarray,
    x: np.ndarray,
    lam: np.ndarray,
    zul: np.ndarray,
    zuu: np.ndarray,
    zxl: np.ndarray,
    zxu: np.ndarray,
    g: np.ndarray,
    nuE: float,
    state_i: np.ndarray,
    state_f: np.ndarray,
) -> None: ...
def certificate(
    fdata: np.ndarray,
    idata: np.ndarray,
    x0: np.ndarray,
    S: np.ndarray,
    u: np.ndarray,
    x: np.ndarray,
    lam: np.ndarray,
    zul: np.ndarray,
    zuu: np.ndarray,
    zxl: np.ndarray,
    zxu: np.ndarray,
    g: np.ndarray,
    nuE: float,
) -> tuple[float, float, float]: ...
def objective_violation(
    fdata: np.ndarray, idata: np.ndarray, u: np.ndarray, x: np.ndarray
) -> tuple[float, float]: ...
def warm_prepare(handle: _WarmHandle) -> bool: ...
def solve_batch(
    handle: _WarmHandle,
    X0: np.ndarray,
    S: np.ndarray,
    out_i: np.ndarray,
    out_f: np.ndarray,
    bufs: np.ndarray,
    opts: np.ndarray,
    warm_rounds: int,
    start: bool,
    general: bool,
) -> None: ...
def warm_solve_batch(
    handle: _WarmHandle,
    X0: np.ndarray,
    S: np.ndarray,
    ucodes: np.ndarray,
    tol: float,
    rounds: int,
    U: np.ndarray,
    ok: np.ndarray,
) -> None: ...
def active_set_jacobian(
    A: np.ndarray,
    B: np.ndarray,
    C: np.ndarray,
    Q2: np.ndarray,
    R2: np.ndarray,
    ucode: np.ndarray,
    gsign: np.ndarray,
    energy_row: bool,
    row_idx: np.ndarray,
    J: np.ndarray,
) -> bool: ...
def first_action_rows(
    A: np.ndarray,
    B: np.ndarray,
    C: np.ndarray,
    Q2: np.ndarray,
    R2: np.ndarray,
    fixed: np.ndarray,
    state: np.ndarray,
    rows: np.ndarray,
) -> bool: ...
