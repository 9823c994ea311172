"""The level-K game's scalar work in C (gcc, ctypes), bit for bit the numpy path's results.

``GameModel`` computes a decision in three stages: the feature vector of the two states (plain
Python), one matrix product (numpy / BLAS), and the lateral cap, the gather into the reward
matrix and the level choices (small numpy calls). This module does the first and the last stage
in C and leaves the matrix product to the very same numpy call, so that every number is the
numpy path's own, not merely close to it:

- the features repeat the Python arithmetic operation by operation (``-ffp-contract=off``: no
  fused multiply-add; ``-fno-builtin-sin/cos``: ``sin`` and ``cos`` are the C library's, as
  Python's ``math`` calls them, never folded or merged into ``sincos``);
- the lateral sum runs over the samples in order, as numpy's ``sum(axis=0)`` does on a
  C-contiguous block; min, abs, the gather, the sum and the rounding ``rint(R * 1e9)`` are exact
  IEEE operations;
- argmax / argmin keep the first index of the extreme (a NaN counts as the extreme, as in numpy).

Tests compare both paths bit for bit on random states. The library is cached like the MPC's
(``controllers.mpc_compiled.cache_dir``), keyed by a hash of the source and the flags; without
gcc and without a cached library, ``load`` raises and the model keeps the numpy path. Loaded as
the MPC's library is: keeping the GIL during a call in the live server, releasing it elsewhere
(``controllers.mpc_compiled.keep_gil``).
"""

from __future__ import annotations

import ctypes
import hashlib
import logging
import shutil
from pathlib import Path

from controllers.mpc_compiled import build_lock, cache_dir, compile_library, load_shared

log = logging.getLogger(__name__)

CFLAGS = ("-O2", "-shared", "-fPIC", "-ffp-contract=off", "-fno-builtin-sin", "-fno-builtin-cos")
"""gcc flags: no contraction, the C library's sin and cos: the C arithmetic is Python's, operation by operation."""
BUILD_TIMEOUT_S = 120.0
"""Longest compile [s]."""
ABI_VERSION = 1
"""Checked against the loaded library's ``racelab_game_abi``."""

SOURCE = r"""
#include <math.h>

typedef long long ll;

ll racelab_game_abi(void) { return @ABI@; }

/* One robot's features, as GameModel.feature_vector: x, y, vx, vy, ax, ay, x + distance(a_i),
   end speed(a_i), with the distances of controllers.trajectories.longitudinal_target. */
static void robot_features(double x, double y, double theta, double v, double w, double a,
                           double v_max, const double *acc, ll na, double T, double *f) {
    double c = cos(theta), sn = sin(theta);
    double turn = v * w;
    double vx = v * c;
    f[0] = x;
    f[1] = y;
    f[2] = vx;
    f[3] = v * sn;
    f[4] = a * c - turn * sn;
    f[5] = a * sn + turn * c;
    for (ll i = 0; i < na; ++i) {
        double ai = acc[i];
        double half = ai * 0.5;
        double t0 = 0.0, distance = 0.0, v_mid;
        if (ai != 0.0) {
            double t_stop = (0.0 - vx) / ai, t_cap = (v_max - vx) / ai;
            if (t_cap < t_stop) {
                double swap = t_stop;
                t_stop = t_cap;
                t_cap = swap;
            }
            double cuts[2] = {t_stop, t_cap};
            for (int k = 0; k < 2; ++k) {
                double t1 = cuts[k];
                if (0.0 < t1 && t1 < T) {
                    v_mid = vx + half * (t0 + t1);
                    if (v_mid >= v_max) distance += v_max * (t1 - t0);
                    else if (v_mid > 0.0) distance += v_mid * (t1 - t0);
                    t0 = t1;
                }
            }
        }
        v_mid = vx + half * (t0 + T);
        if (v_mid >= v_max) distance += v_max * (T - t0);
        else if (v_mid > 0.0) distance += v_mid * (T - t0);
        f[6 + i] = x + distance;
        double end = vx + ai * T;
        double low = (0.0 > end) ? 0.0 : end;         /* Python max(end, 0.0) */
        f[6 + na + i] = (v_max < low) ? v_max : low;  /* Python min(low, v_max) */
    }
}

/* params: [na, T, v_max ego, v_max opponent, accelerations (na)]; f: 1 + 2 (6 + 2 na). */
void racelab_game_features(double ex, double ey, double eth, double ev, double ew, double ea,
                           double ox, double oy, double oth, double ov, double ow, double oa,
                           const double *params, double *f) {
    ll na = (ll)params[0];
    double T = params[1];
    const double *acc = params + 4;
    f[0] = 1.0;
    robot_features(ex, ey, eth, ev, ew, ea, params[2], acc, na, T, f + 1);
    robot_features(ox, oy, oth, ov, ow, oa, params[3], acc, na, T, f + 1 + 6 + 2 * na);
}

static ll first_max(const double *r, ll n, ll stride) {
    ll best = 0;
    if (isnan(r[0])) return 0;
    for (ll i = 1; i < n; ++i) {
        double v = r[i * stride];
        if (isnan(v)) return i;
        if (v > r[best * stride]) best = i;
    }
    return best;
}

static ll first_min(const double *r, ll n, ll stride) {
    ll best = 0;
    if (isnan(r[0])) return 0;
    for (ll i = 1; i < n; ++i) {
        double v = r[i * stride];
        if (isnan(v)) return i;
        if (v < r[best * stride]) best = i;
    }
    return best;
}

/* dims: [L, P, Q, C, opponent levels, ego levels]; out: L longitudinal entries, then P x Q gaps;
   weights: [w3, t_w]; pair_long, pair_lat: (C+1)^2 indices; lateral: Q scratch;
   reward, scaled: (C+1)^2; choices: opponent levels, then ego levels. */
void racelab_game_levels(const double *out, const ll *dims, const double *weights,
                         const ll *pair_long, const ll *pair_lat, double *lateral,
                         double *reward, double *scaled, ll *choices) {
    ll L = dims[0], P = dims[1], Q = dims[2], C = dims[3], n_opp = dims[4], n_ego = dims[5];
    double block = weights[0], cap = weights[1];
    const double *gaps = out + L;
    for (ll q = 0; q < Q; ++q) {
        double g = fabs(gaps[q]);
        lateral[q] = (g < cap || isnan(g)) ? g : cap; /* numpy minimum: NaN propagates */
    }
    for (ll t = 1; t < P; ++t) {
        const double *row = gaps + t * Q;
        for (ll q = 0; q < Q; ++q) {
            double g = fabs(row[q]);
            lateral[q] += (g < cap || isnan(g)) ? g : cap;
        }
    }
    if (block != 1.0)
        for (ll q = 0; q < Q; ++q) lateral[q] = block * lateral[q];
    ll n = C + 1;
    for (ll k = 0; k < n * n; ++k) {
        reward[k] = out[pair_long[k]] + lateral[pair_lat[k]];
        scaled[k] = rint(reward[k] * 1e9);
    }
    /* level 0: against the stationary other robot (last column / last row) */
    ll *opp = choices, *ego = choices + n_opp;
    opp[0] = first_max(scaled + C, C, n);
    ego[0] = first_min(scaled + C * n, C, 1);
    ll no = 1, ne = 1;
    while (ne < n_ego) {
        ll previous_opponent = opp[no - 1];
        if (no < n_opp) {
            opp[no] = first_max(scaled + ego[ne - 1], C, n);
            ++no;
        }
        ego[ne] = first_min(scaled + previous_opponent * n, C, 1);
        ++ne;
    }
}
""".replace("@ABI@", str(ABI_VERSION))


def library_path(directory: Path | None = None) -> Path:
    """Cached library for this source and these flags."""
    digest = hashlib.sha256(json_key().encode()).hexdigest()[:20]
    return (directory or cache_dir()) / f"game_{digest}.so"


def json_key() -> str:
    """Everything that enters the library: the source and the compiler flags."""
    return repr((SOURCE, CFLAGS))


def build(path: Path) -> None:
    """Compile the source to ``path`` (atomic: built next to it, then moved into place)."""
    compile_library(SOURCE, path, cflags=CFLAGS, timeout_s=BUILD_TIMEOUT_S)


def load() -> ctypes.CDLL:
    """The compiled game library, from the cache or built now (RuntimeError if neither works)."""
    path = library_path()
    if not path.exists():
        if shutil.which("gcc") is None:
            raise RuntimeError("gcc not found on PATH and no cached game library")
        path.parent.mkdir(parents=True, exist_ok=True)
        with build_lock(path.with_suffix(".lock")):
            if not path.exists():
                log.info("building the level-K game in C: %s", path)
                build(path)
    lib = load_shared(path)
    lib.racelab_game_abi.restype = ctypes.c_longlong
    if lib.racelab_game_abi() != ABI_VERSION:
        raise RuntimeError(f"cached game library {path} has another ABI")
    pointer = ctypes.c_void_p
    lib.racelab_game_features.argtypes = [ctypes.c_double] * 12 + [pointer, pointer]
    lib.racelab_game_features.restype = None
    lib.racelab_game_levels.argtypes = [pointer] * 9
    lib.racelab_game_levels.restype = None
    return lib
