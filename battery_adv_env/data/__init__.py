"""Data layer: the paper's synthetic ARIMA series and the PJM hourly load data.

* ``arima_series`` / ``paper_arima_series``: the synthetic ARMA(1, 1) series of
  Sec. IV, bit-compatible with the authors' published generator.
* ``load_pjm`` / ``paper_pjm_windows``: the Kaggle "Hourly Energy Consumption"
  files (PJM Interconnection), cleaned onto a complete hourly grid by a recorded
  policy, and the paper's 10 AEP windows of 120 hours.
* ``fetch`` / ``verify``: download the data with kagglehub and check its sha256.
"""

from battery_adv_env.data._errors import ChecksumError, DataFormatError, DataNotFoundError
from battery_adv_env.data._paths import ENV_VAR, cache_dir, data_dir
from battery_adv_env.data.arima import (
    PAPER_ARIMA_HORIZON,
    PAPER_ARIMA_SEEDS,
    ArimaParams,
    arima_params,
    arima_series,
    paper_arima_series,
)
from battery_adv_env.data.fetch import (
    EXPECTED_SHA256,
    KAGGLE_DATASET,
    add_data_commands,
    data_main,
    fetch,
    verify,
)
from battery_adv_env.data.outliers import flag_outliers
from battery_adv_env.data.pjm import (
    PAPER_PJM_HOURS,
    PAPER_PJM_REGION,
    PAPER_PJM_STARTS,
    REGIONS,
    clear_cache,
    load_pjm,
    paper_pjm_windows,
    pjm_window,
    region_file,
    regions,
)

__all__ = [
    "ENV_VAR",
    "EXPECTED_SHA256",
    "KAGGLE_DATASET",
    "PAPER_ARIMA_HORIZON",
    "PAPER_ARIMA_SEEDS",
    "PAPER_PJM_HOURS",
    "PAPER_PJM_REGION",
    "PAPER_PJM_STARTS",
    "REGIONS",
    "ArimaParams",
    "ChecksumError",
    "DataFormatError",
    "DataNotFoundError",
    "add_data_commands",
    "arima_params",
    "arima_series",
    "cache_dir",
    "clear_cache",
    "data_dir",
    "data_main",
    "fetch",
    "flag_outliers",
    "load_pjm",
    "paper_arima_series",
    "paper_pjm_windows",
    "pjm_window",
    "region_file",
    "regions",
    "verify",
]
