"""socialfg.imputation stage: occupancy map q(x) (Eq. product_p(ties)) and Alg. 1 sampling."""
from socialfg.imputation.calibration import calibration_samples, fit_calibration
from socialfg.imputation.occupancy import OccupancyState, build_state, occupancy_map, q_support
from socialfg.imputation.sampling import impute
from socialfg.imputation.walkable import walkable_map, walkable_on_grid

__all__ = ["OccupancyState", "build_state", "calibration_samples", "fit_calibration", "impute",
           "occupancy_map", "q_support", "walkable_map", "walkable_on_grid"]
