"""Quality presets: a budget and parameters per integrator, in this one place.

Each preset is the measured point (tests/bench/results/summary.md, 2026-12-13)
where the hardest example scene reaches its relMSE target (eps = 1e-2), with
every integrator default as measured there (pt rr_depth 8; pm 100k photons per
pass, radius 2% of the scene, alpha 2/3):

| preset  | relMSE target | pt spp (median scene / hardest) | pm passes (median / hardest) |
|---------|---------------|---------------------------------|------------------------------|
| draft   | 0.1           | 1 / 8 (underwater)              | 1 / 1                        |
| preview | 0.01          | 8 / 64 (underwater)             | 2 / 8 (glass)                |
| final   | 0.001         | 64 / 256 (underwater)           | 32 / 64 (glass)              |

max_depth 8 for draft and preview: 1.10x more efficient than 12 over the
scenes, for 0.4% of the Cornell box's energy. A render's own budget and params
win over its preset's.
"""

PRESETS: dict[str, dict[str, dict]] = {
    "draft": {
        "pt": {"budget": {"spp": 8}, "params": {"max_depth": 8}},
        "pm": {"budget": {"passes": 1}, "params": {}},
    },
    "preview": {
        "pt": {"budget": {"spp": 64}, "params": {"max_depth": 8}},
        "pm": {"budget": {"passes": 8}, "params": {}},
    },
    "final": {
        "pt": {"budget": {"spp": 256}, "params": {}},
        "pm": {"budget": {"passes": 64}, "params": {}},
    },
}
