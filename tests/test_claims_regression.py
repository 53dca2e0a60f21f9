"""Claims regression: no claim may stop or start passing without the committed list changing."""

import json

from jaw_sim_pkg.model.parameters import PARAMETER_SETS
from jaw_sim_pkg.reproduce import regression


def test_the_claims_each_set_meets_match_the_committed_list():
    committed = json.loads(regression.MET_FILE.read_text())
    assert set(committed) == set(PARAMETER_SETS)
    msgs = regression.changes(committed, regression.current())
    assert not msgs, '\n'.join(msgs)


def test_a_changed_verdict_is_named_with_its_old_and_new_values():
    committed = {s: {'met': ['R1a', 'R2'], 'values': {'R1a': 81.0, 'R2': 9.1, 'R3a': 70.0}}
                 for s in PARAMETER_SETS}
    now = {s: {'met': ['R1a', 'R3a'], 'values': {'R1a': 81.0, 'R2': 12.4, 'R3a': 84.1}}
           for s in PARAMETER_SETS}
    msgs = regression.changes(committed, now)
    assert len(msgs) == 2 * len(PARAMETER_SETS)
    assert any(m.startswith('paper: claim R2 stopped passing (model value 9.1 -> 12.4)')
               for m in msgs)
    assert any(m.startswith('paper: claim R3a started passing (model value 70.0 -> 84.1)')
               for m in msgs)
    assert regression.changes(committed, committed) == []
