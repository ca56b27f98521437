"""Tools to compare parameter profiles on the simulated paper arena.

The profiles themselves are registered in :data:`sentinel_slam.params.PROFILES` (``paper`` =
the paper's method exactly; ``deployment`` = real buildings, the shipping default); this
package holds what compares them.
"""

from .compare import (
    ProfileComparison,
    auc_lower,
    compare_profiles_on_arena,
    profile_labels,
    render_side_by_side,
    separation_metrics,
)

__all__ = ["ProfileComparison", "auc_lower", "compare_profiles_on_arena", "profile_labels",
           "render_side_by_side", "separation_metrics"]
