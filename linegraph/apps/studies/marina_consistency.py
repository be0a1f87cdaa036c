"""Echo twins and scan-to-scan NIS of the marina line sets, from the command line
(the figures of docs/MARINA.md): ``python -m linegraph.apps.studies.marina_consistency``."""

from __future__ import annotations

import argparse
from dataclasses import replace

import numpy as np

from linegraph.sources.marina.config import MarinaConfig
from linegraph.sources.marina.consistency import echo_twins, scan_to_scan_nis
from linegraph.sources.marina.source import build_stream, load_data


def main(argv=None) -> int:
    """``python -m linegraph.apps.studies.marina_consistency [--consume M]``: twin rate and scan-to-scan NIS
    of the bundled log's line sets (defaults, or another ``MsisHoughParams.consume``)."""
    p = argparse.ArgumentParser(prog="python -m linegraph.apps.studies.marina_consistency", description=main.__doc__)
    p.add_argument("--consume", type=float, default=None, help="band removed by each line (m); default: MsisHoughParams")
    p.add_argument("--floor-scale", type=float, default=1.0, help="scale both line-covariance floors")
    p.add_argument("--data", default=None, help="a bundle or the original files (default: bundled)")
    a = p.parse_args(argv)
    cfg = MarinaConfig()
    lines = cfg.scan.lines if a.consume is None else replace(cfg.scan.lines, consume=a.consume)
    lines = replace(lines, sigma_rho_min=lines.sigma_rho_min * a.floor_scale,
                    sigma_theta_min_deg=lines.sigma_theta_min_deg * a.floor_scale)
    stream = build_stream(load_data(a.data), replace(cfg, scan=replace(cfg.scan, lines=lines)))
    share, drho = echo_twins(stream)
    nis = scan_to_scan_nis(stream)
    n = sum(len(e.lines) for e in stream.events if hasattr(e, "lines"))
    print(f"consume {lines.consume} m, floors {lines.sigma_rho_min:.3f} m / {lines.sigma_theta_min_deg:.2f} deg: "
          f"{n} lines, {100 * share:.1f} % with a twin ({drho.size} pairs); scan-to-scan NIS over {nis.size}: "
          f"mean {nis.mean():.2f}, median {np.median(nis):.2f} (chi2(2) truncated at 9.21: 1.90, 1.37)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
