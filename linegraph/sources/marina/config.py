"""Settings of a marina run: how the log becomes events and how the run is scored, and the
backend settings the marina uses (reasons for every value: docs/MARINA.md)."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Optional

from linegraph.errors import ConfigError
from linegraph.limits import MAX_DURATION, check_fields, non_negative, positive
from linegraph.estimation.backends.config import AssociationConfig, BackendConfig, GraphConfig
from linegraph.frontend.msis_hough import MsisHoughParams
from linegraph.sources.marina.navigation import NavConfig
from linegraph.sources.marina.scans import ScanConfig


@dataclass(frozen=True)
class MarinaConfig:
    """The log's side of a run: navigation, scans, and the evaluation against DGPS."""

    nav: NavConfig = field(default_factory=NavConfig)
    scan: ScanConfig = field(default_factory=ScanConfig)
    #: seconds at the start of the estimate of the drift view's rigid fit onto DGPS
    #: (``xy_error_window_fit_*``: the error after it is not hidden by any fit); the figure of
    #: record is after a fit over the whole log, as evo_ape --align makes it
    align_window: float = 300.0
    #: the errors from this many seconds after the first keyframe on are reported apart: the
    #: second half of the log, which no DGPS-looking choice may use (docs/MARINA.md, protocol)
    split_at: float = 1500.0
    #: when a navigation log (DVL, MTi) starts late or ends early against the scans, run
    #: on the part every log covers, with a warning; False refuses such a log, since a short
    #: log is usually a truncated copy and would leave scans unestimated without a word
    #: (linegraph.sources.marina.coverage). A short DGPS (the truth) is never refused: one warning
    #: names the span it covers, and the run keeps the scans inside it
    allow_partial_navigation: bool = False
    #: check every file of a bundle folder against its SHA256SUMS when it is loaded (10 ms):
    #: a file that differs is refused, since a run on an edited copy would look like the
    #: shipped log's. False runs on a deliberately edited copy, with one warning naming the
    #: files that differ (linegraph.sources.datasets.marina_bundle.verify_bundle)
    verify_checksums: bool = True

    def __post_init__(self) -> None:
        check_fields(self, "marina", {
            "align_window": positive(MAX_DURATION, "s", "a window of the run's time"),
            "split_at": non_negative(MAX_DURATION, "s", "a time within the run"),
        })


def marina_backend_config() -> BackendConfig:
    """The backend settings of the marina run (docs/MARINA.md, "Parameters")."""
    return BackendConfig(
        initial_sigma=(0.01, 0.01, 0.01),
        # gaps of up to 3 m along a wall are one wall: the MSIS sees the quays in pieces
        association=AssociationConfig(alpha=0.99, max_gap=3.0),
        # a wall's echo band gives heavy-tailed line errors; every line backend uses the same kernel
        robust="cauchy",
        min_observations=2,
        # 218 keyframes make a small graph: relinearise every step and iSAM2 converges to the
        # batch solution (0.008 on anchored landmarks gives the errors 0.01 gave on W lines,
        # within 0.01 m); batch re-solves every 2 keyframes so association sees fresh poses.
        # No DVL scale estimate: chosen by map entropy (python -m linegraph.apps.studies.marina_select).
        # Strict merging (0.999): map entropy 9.5662 -> 9.5641 (iSAM2), 9.571 -> 9.566 (batch),
        # near-duplicate pairs 24 / 52 -> 17 / 45 (docs/MARINA.md, "Sided association")
        # (0.008 on lengths too: the marina's results were chosen with it)
        graph=GraphConfig(batch_every=2, relinearize_threshold=0.008, relinearize_threshold_length=0.008,
                          relinearize_skip=1,
                          confirm_observations=1, odometry_scale_sigma=None, merge_alpha=0.999),
    )


@dataclass(frozen=True)
class WallSettings:
    """How the marina keeps one landmark per wall, for one backend family: the frontend's
    streak test and what association does with a line on a mapped face. Defaults: neither
    (docs/MARINA.md, "One landmark per wall")."""

    #: the frontend's streak test (``MsisHoughParams.min_bearing_span_deg``); 0: off
    min_bearing_span_deg: float = 0.0
    #: distinct pings a line needs (``MsisHoughParams.min_pings``, the streak test by count); 0: any
    min_pings: int = 0
    #: ``AssociationConfig.absorb`` (deg, m) or None
    absorb: Optional[tuple[float, float]] = None
    #: ``AssociationConfig.absorb_as``: "drop", "observation" or "extent"
    absorb_as: str = "drop"

    def __post_init__(self) -> None:
        # the fields' own checks, where they live
        MsisHoughParams(min_bearing_span_deg=self.min_bearing_span_deg, min_pings=self.min_pings)
        AssociationConfig(absorb=self.absorb, absorb_as=self.absorb_as)


def _graph_walls() -> WallSettings:
    # chosen per family by the DGPS-free rule of docs/MARINA.md, "One landmark per wall"
    return WallSettings(min_bearing_span_deg=3.0, absorb=(15.0, 5.0), absorb_as="drop")


@dataclass(frozen=True)
class WallFamilies:
    """:class:`WallSettings` per backend family (``BACKEND_FAMILIES``): the factor graphs'
    (isam2, batch) and the filters' (ekf, ukf). Each family has its own because the DGPS-free
    rule judges each on its own maps (docs/MARINA.md, "One landmark per wall")."""

    #: isam2, batch: a line whose echoes span under one 3-deg beam width is a streak, and an
    #: unmatched line within 15 deg / 5 m of a mapped face is dropped (as an observation of
    #: that face it would be an outlier of its own noise: the rule's consistency item)
    graph: WallSettings = field(default_factory=_graph_walls)
    #: ekf, ukf: neither, since every variant tried made their maps less sharp
    filter: WallSettings = field(default_factory=WallSettings)

    def of(self, family: Optional[str]) -> WallSettings:
        """The settings of ``family`` ("graph", "filter"; None, dead reckoning: neither)."""
        return WallSettings() if family is None else getattr(self, family)


def with_walls(marina: MarinaConfig, backend: BackendConfig, walls: WallSettings) -> tuple[MarinaConfig, BackendConfig]:
    """``marina`` and ``backend`` with ``walls`` written into the extractor and association.

    Those four fields are set for the marina only through :class:`WallFamilies`; a value
    set on them directly would be overwritten, so it is refused (a :class:`ConfigError`
    naming the key to use instead)."""
    base_lines, base_assoc = MsisHoughParams(), AssociationConfig()
    lines, assoc = marina.scan.lines, backend.association
    for key, got, default, family_key in (
            ("marina.scan.lines.min_bearing_span_deg", lines.min_bearing_span_deg, base_lines.min_bearing_span_deg,
             "min_bearing_span_deg"),
            ("marina.scan.lines.min_pings", lines.min_pings, base_lines.min_pings, "min_pings"),
            ("backend.association.absorb", assoc.absorb, base_assoc.absorb, "absorb"),
            ("backend.association.absorb_as", assoc.absorb_as, base_assoc.absorb_as, "absorb_as")):
        if got != default:
            raise ConfigError(f"{key} is set per backend family on the marina: use walls.graph.{family_key} "
                              f"(isam2, batch) or walls.filter.{family_key} (ekf, ukf) instead")
    lines = replace(lines, min_bearing_span_deg=walls.min_bearing_span_deg, min_pings=walls.min_pings)
    assoc = replace(assoc, absorb=walls.absorb, absorb_as=walls.absorb_as)
    return (replace(marina, scan=replace(marina.scan, lines=lines)), replace(backend, association=assoc))
