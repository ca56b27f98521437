"""Parameter profiles beyond the paper's (issue 8) and tools to compare them.

The profiles themselves are registered in :data:`sentinel_slam.params.PROFILES` (``paper`` =
SPEC 2 exactly; ``deployment`` = real buildings); this package holds what compares them.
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
