"""Action selection: the rules (:mod:`drlr.selection.rules`, pure tensor functions) and
:class:`ActionSelector` (:mod:`drlr.selection.selector`), which applies them while acting.
The rules are registered in :mod:`drlr.selection.registry` (name -> reference side + choice
function); the built-in ones are defined in :mod:`drlr.selection.rules`.
"""

from drlr.selection.nearest import NearestDemos, nearest_demo_states, whiten
from drlr.selection.registry import (
    DEMO_MEAN,
    DEMO_SIDES,
    NEAREST_DEMOS,
    NONE,
    SIDES,
    STATE,
    Rule,
    get_rule,
    register_rule,
    rule_names,
)
from drlr.selection.rules import (
    METRICS,
    check_rule,
    critic_values,
    ensemble_q,
    masked_mean,
    min_over_heads,
    online_weight,
    random_heads,
    select_reference,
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
from drlr.selection.settings import Selection

__all__ = [
    "ActionSelector",
    "NearestDemos",
    "DEMO_MEAN",
    "DEMO_SIDES",
    "EVAL_MODES",
    "InferenceMode",
    "METRICS",
    "NEAREST_DEMOS",
    "NONE",
    "Rule",
    "SIDES",
    "STATE",
    "Selection",
    "get_rule",
    "register_rule",
    "rule_names",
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
