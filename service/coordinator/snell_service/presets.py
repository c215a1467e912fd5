"""Quality presets: a budget and parameters per integrator, in this one place.

Placeholders until the issue-6 benchmark measures the speed-accuracy trade; its
table says which measured point each preset becomes. A render's own budget and
params win over its preset's.
"""

PRESETS: dict[str, dict[str, dict]] = {
    "draft": {
        "pt": {"budget": {"spp": 16}, "params": {"max_depth": 6}},
        "pm": {"budget": {"passes": 8}, "params": {"photons_per_pass": 50000}},
    },
    "preview": {
        "pt": {"budget": {"spp": 128}, "params": {}},
        "pm": {"budget": {"passes": 32}, "params": {}},
    },
    "final": {
        "pt": {"budget": {"target_rel_error": 0.02}, "params": {}},
        "pm": {"budget": {"passes": 256}, "params": {"photons_per_pass": 200000}},
    },
}
