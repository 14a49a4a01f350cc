"""Drake's `SymbolicVectorSystem` as a stateless function, for signals evaluated in C++.

A `SymbolicVectorSystem` without state aborts the process in any continuous diagram (pydrake
1.51: symbolic_vector_system.cc:353 DoCalcTimeDerivatives() requires `dynamics_.size() > 0`;
with `time_period > 0`, line 352 requires `time_period_ == 0.0`). `output_function` therefore
gives it one continuous state with derivative 0 that nothing reads. Its integration error is
exactly 0 and Drake's error norm is a maximum over states, so it does not change a run's steps.
"""

from __future__ import annotations

from typing import Sequence

import pydrake.symbolic as sym
from pydrake.systems.primitives import SymbolicVectorSystem


def output_function(
    output: Sequence[sym.Expression],
    *,
    input: Sequence[sym.Variable] = (),
    time: sym.Variable | None = None,
) -> SymbolicVectorSystem:
    """A system whose output port is `output` evaluated (in C++) at the input port's values
    `input` and the context's `time`, with the placeholder state of the module docstring."""
    placeholder = sym.Variable("placeholder")
    return SymbolicVectorSystem(time=time, state=[placeholder], input=list(input),
                                dynamics=[sym.Expression(0.0)], output=list(output))
