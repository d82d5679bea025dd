"""What is checked: the PCTL property language (:mod:`.parser`), the default properties of
a run (:mod:`.defaults`) and the same properties checked on recorded episodes, which gives
every Monte Carlo column (:mod:`.trace_check`).
"""
