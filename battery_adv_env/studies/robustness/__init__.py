"""The robustness report (``battery-adv robustness``): every controller against every attack.

`sweep` (the open-loop rows with certificates and detection), `replanning` (the
closed-loop rows), `tradeoff` (the price of stealth), `table` / `summary` /
`figures` (what is written), `report` (`report_robustness`, `write_robustness`).
"""
