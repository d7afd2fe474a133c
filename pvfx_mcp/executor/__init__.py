"""Restricted executor for LLM-written field functions.

``compile_field(source)`` validates (allowlist AST) and compiles in the caller;
``FieldExecutor.evaluate(...)`` runs the program in a pool of sandboxed worker
processes, fairly between owners (sessions), within a per-call field-time budget
(``FieldExecutor.scope``). The contract (names, limits, the ctx registry) is data
in ``contract.py`` (``CONTRACT_MARKDOWN``).
"""

from pvfx_mcp.executor.budget import FieldBudget, FieldBudgetExceeded
from pvfx_mcp.executor.contract import CONTRACT_MARKDOWN
from pvfx_mcp.executor.executor import FieldExecutor, get_default_executor
from pvfx_mcp.executor.outcomes import FieldFailure, FieldRefused, Outcome
from pvfx_mcp.executor.program import FieldProgram, compile_field

__all__ = ["CONTRACT_MARKDOWN", "FieldBudget", "FieldBudgetExceeded", "FieldExecutor", "FieldFailure", "FieldProgram",
           "FieldRefused", "Outcome", "compile_field", "get_default_executor"]
