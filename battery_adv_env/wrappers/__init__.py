"""Gymnasium wrappers: `ForecastAttack` tampers with the forecast an env shows its agent."""

from battery_adv_env.wrappers.forecast_attack import ForecastAttack

__all__ = ["ForecastAttack"]
