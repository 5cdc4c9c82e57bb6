"""Action selection: the rules (:mod:`drlr.selection.rules`, pure tensor functions) and
:class:`ActionSelector` (:mod:`drlr.selection.selector`), which applies them while acting.
The rules are listed in :mod:`drlr.selection.rules`.
"""

from drlr.selection.rules import (
    DEMO_RULES,
    METRICS,
    RULES,
    check_rule,
    critic_values,
    ensemble_q,
    masked_mean,
    min_over_heads,
    nearest_demo_states,
    online_weight,
    random_heads,
    select_reference,
    whiten,
)
from drlr.selection.selector import (
    EVAL_MODES,
    ActionSelector,
    InferenceMode,
    load_selector_values,
    reference_action,
    refresh_selector,
    selector_values,
)

__all__ = [
    "ActionSelector",
    "DEMO_RULES",
    "EVAL_MODES",
    "InferenceMode",
    "METRICS",
    "RULES",
    "check_rule",
    "critic_values",
    "ensemble_q",
    "load_selector_values",
    "masked_mean",
    "min_over_heads",
    "nearest_demo_states",
    "online_weight",
    "random_heads",
    "reference_action",
    "refresh_selector",
    "select_reference",
    "selector_values",
    "whiten",
]
