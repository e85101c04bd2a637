"""Independent scalar re-statements of the docs/CONTROL.md equations, one joint at a time.

Written from the document, not from umac_ctrl.control, so that the tests compare two
implementations of the same contract.
"""

from __future__ import annotations

import math

import numpy as np


def sgn(x):
    return 0.0 if x == 0 else (1.0 if x > 0 else -1.0)


def sigp(x, a):
    return abs(x) ** a * sgn(x)


def ftstsmc_joint(e, de, ddqd, w, g, dt):
    """(v, s, a_eq, w_next) of FTSTSMC for one joint; g holds the gains."""
    s = de + sigp(e, g["alpha"]) + sigp(e, g["beta"])
    a_eq = (g["alpha"] * max(abs(e), g["eps"]) ** (g["alpha"] - 1) * de
            + g["beta"] * abs(e) ** (g["beta"] - 1) * de)
    v = (-ddqd + a_eq + g["rho"] * sgn(s) + g["k1"] * sigp(s, 0.5) + g["k3"] * sigp(s, 1.5) - w)
    if g["w_law"] == "uniform":
        wdot = -g["k2"] * sgn(s) - g["k4"] * sigp(s, 2)
    else:
        wdot = -g["k2"] * sigp(s, 0.5) - g["k4"] * sigp(s, 1.5)
    return v, s, a_eq, w + dt * wdot


def iftstsmc_joint(q, dq, e, de, ddqd, w, W, g, dt):
    """(v, s, fhat, W_next, w_next) of IFTSTSMC for one joint (gains/RBF settings in g)."""
    s = de + sigp(e, g["alpha"]) + sigp(e, g["beta"])
    a_eq = (g["alpha"] * max(abs(e), g["eps"]) ** (g["alpha"] - 1) * de
            + g["beta"] * abs(e) ** (g["beta"] - 1) * de)
    z = np.array([(q - g["q_center"]) / g["q_span"], dq / g["v_span"]])
    h = np.array([math.exp(-float(np.sum((z - c) ** 2)) / (2 * g["width"] ** 2))
                  for c in g["centres"]])
    fhat = float(W @ h)
    v = fhat - ddqd + a_eq + g["k1"] * sigp(s, 0.5) + g["k3"] * sigp(s, 1.5) - w
    if g["w_law"] == "uniform":
        wdot = -g["k2"] * sgn(s) - g["k4"] * sigp(s, 2)
    else:
        wdot = -g["k2"] * sigp(s, 0.5) - g["k4"] * sigp(s, 1.5)
    if g["adapt"] == "paper":
        Wdot = 3 * (g["k2"] + g["k1"] ** 2) * sigp(s, 2) * h
    else:
        Wdot = g["gamma"] * s * h - g["leakage"] * g["gamma"] * W
    W_next = W + dt * Wdot
    norm = float(np.linalg.norm(W_next))
    if norm > g["w_max"]:
        W_next = W_next * (g["w_max"] / norm)
    return v, s, fhat, W_next, w + dt * wdot


def ftstsmc1_joint(e, de, ddqd, w, g, dt):
    s = de + g["c"] * e
    v = -ddqd + g["c"] * de + g["k1"] * sigp(s, 0.5) + g["k3"] * sigp(s, 1.5) - w
    wdot = -g["k2"] * sgn(s) - g["k4"] * sigp(s, 2)
    return v, s, w + dt * wdot


def ftsmc_joint(e, de, ddqd, g):
    s = de + g["lam"] * sigp(e, g["gamma"])
    v = (-ddqd + g["lam"] * g["gamma"] * max(abs(e), g["eps"]) ** (g["gamma"] - 1) * de
         + g["eta"] * sgn(s) + g["ks"] * s)
    return v, s


def pd_joint(e, de, ddqd, g):
    return -ddqd + g["kd"] * de + g["kp"] * e


class CoupledModel:
    """A fixed, fully coupled nominal model: M̂ symmetric positive definite, bias = C·q̇ + G·q."""

    def __init__(self, n: int, seed: int = 3) -> None:
        rng = np.random.default_rng(seed)
        a = rng.normal(size=(n, n))
        self.M = a @ a.T + n * np.eye(n)
        self.C = rng.normal(size=(n, n))
        self.G = rng.normal(size=(n, n))

    def mass(self, q):
        return self.M

    def bias(self, q, dq):
        return self.C @ dq + self.G @ q
