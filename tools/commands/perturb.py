"""``swarmpose scenario perturb FILE.g2o``: noisy variants of a pose graph for the paper's experiments.

* ``--eta η [--reference SOL.g2o]``: the paper's (58)/(59), the measurement noise relative to a
  reference solution scaled by η (the reference defaults to this file's RS+PS solution);
* ``--rot-noise-deg D --trans-noise σ [--reference SOL.g2o] [--seed S]``: isotropic rotation noise
  (per-axis std D degrees, random axes) and Gaussian translation noise (std σ) on the reference's
  noise-free measurements, or on the file's own without ``--reference`` (Appendix I); the weights
  follow the noise (``--weights noise``, default) or stay (``--weights keep``).

The output holds the new edges and a VERTEX guess chained along them (odometry first).
"""

from __future__ import annotations

import argparse

import numpy as np

from swarmpose.errors import InputError, SwarmposeError
from swarmpose.problem.graph import PoseGraph
from swarmpose.pgo.cost import sesync_cost
from swarmpose.pgo.noise import add_isotropic_noise, scale_noise
from swarmpose.pgo.pipeline import solve
from swarmpose.tools.formats.g2o import read_g2o, write_g2o


def register(scenario_sub: argparse._SubParsersAction) -> None:
    """Add ``perturb`` to the ``scenario`` subcommands."""
    p = scenario_sub.add_parser(
        "perturb",
        help="write a noisy variant of a g2o file (η-scaling (58)/(59), or isotropic noise)",
        description=__doc__.split("\n\n", 1)[1],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("file", help="g2o file to perturb")
    p.add_argument("--out", required=True, metavar="NOISY.g2o", help="where to write the noisy graph")
    p.add_argument("--reference", metavar="SOL.g2o", help="reference solution (VERTEX lines, same vertex ids)")
    p.add_argument("--eta", type=float, help="noise factor η of (58)/(59)")
    p.add_argument("--rot-noise-deg", type=float, metavar="D", help="per-axis std of the rotation noise, degrees")
    p.add_argument("--trans-noise", type=float, metavar="SIGMA", help="std of the translation noise, per axis")
    p.add_argument("--seed", type=int, default=0, help="random seed of the isotropic noise (default 0)")
    p.add_argument(
        "--weights", choices=("noise", "keep"), default="noise",
        help="isotropic noise: information from the noise levels (default) or the file's",
    )
    p.set_defaults(func=run)


def _reference(graph: PoseGraph, path: str | None) -> tuple[np.ndarray, np.ndarray]:
    """The reference poses: from ``path``'s VERTEX lines, or this graph's RS+PS solution."""
    if path is None:
        solution = solve(graph)
        return solution.t, solution.R
    ref = read_g2o(path)
    if ref.initial_R is None or ref.initial_t is None:
        raise InputError(path, None, "reference has no VERTEX lines")
    ids = np.arange(graph.n) if graph.ids is None else graph.ids
    ref_ids = np.arange(ref.n) if ref.ids is None else ref.ids
    if ref.dimension != graph.dimension or not np.array_equal(ids, ref_ids):
        raise InputError(path, None, f"reference poses do not match the {graph.dimension}-D vertex ids of the input")
    return ref.initial_t, ref.initial_R


def run(args: argparse.Namespace) -> int:
    isotropic = args.rot_noise_deg is not None or args.trans_noise is not None
    if (args.eta is None) == (not isotropic):
        raise SwarmposeError("give either --eta, or --rot-noise-deg and --trans-noise")
    graph = read_g2o(args.file)
    graph.check_connected(args.file)
    if args.eta is not None:
        if not np.isfinite(args.eta) or args.eta < 0.0:
            raise SwarmposeError(f"--eta must be a finite number ≥ 0, got {args.eta}")
        noisy = scale_noise(graph, *_reference(graph, args.reference), args.eta)
        what = f"η = {args.eta:g}"
    else:
        deg, sigma = args.rot_noise_deg or 0.0, args.trans_noise or 0.0
        if not (np.isfinite(deg) and np.isfinite(sigma)) or deg < 0.0 or sigma < 0.0:
            raise SwarmposeError("noise levels must be finite numbers ≥ 0")
        reference = None if args.reference is None else _reference(graph, args.reference)
        noisy = add_isotropic_noise(
            graph, np.random.default_rng(args.seed), np.deg2rad(deg), sigma, reference, args.weights == "noise"
        )
        what = f"rotation {deg:g}° and translation {sigma:g} per axis, seed {args.seed}"
    try:
        write_g2o(args.out, noisy)
    except OSError as exc:
        raise SwarmposeError(f"cannot write {args.out}: {exc.strerror}") from None
    guess = sesync_cost(noisy, noisy.initial_t, noisy.initial_R).total
    print(f"wrote {args.out}: {noisy.m} measurements of {args.file} with noise {what}; f at the chained guess {guess:.6g}")
    return 0
