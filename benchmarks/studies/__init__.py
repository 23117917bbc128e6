"""Selection before a row is frozen, on seeds below 1000: the training study (:mod:`.study`, with its arms, shared
parameters and tables in :mod:`.study_arms`, :mod:`.study_params`, :mod:`.study_report`), screens of a row
(:mod:`.screen`), small variant studies (:mod:`.variants`) and the betting hyperparameter search (:mod:`.tuning`).
Every arm of the three registries is one type, :class:`.arms.Arm`.
"""
