"""The caller's identity, and the tasks a run can be created on."""

from __future__ import annotations

from fastapi import APIRouter

from backend.demos import expert_mean_return
from backend.envs.metaworld_env import METAWORLD_TASKS
from backend.service.deps import CallerDep, SessionDep, visible_run_ids
from backend.service.errors import ERROR_RESPONSES
from backend.service.schemas import MeOut, TaskOut

router = APIRouter(tags=["me"], responses=ERROR_RESPONSES)


@router.get("/me", summary="Who this token belongs to, and which runs it may teach")
def me(session: SessionDep, caller: CallerDep) -> MeOut:
    u = caller.user
    return MeOut(id=u.id, name=u.name, role=u.role, run_ids=visible_run_ids(session, caller))


@router.get("/tasks", summary="Tasks with a scripted expert (any Gymnasium id is accepted too)")
def tasks(caller: CallerDep) -> list[TaskOut]:
    out = [TaskOut(name=t, family="metaworld", expert_return=expert_mean_return(t)) for t in METAWORLD_TASKS]
    out.append(TaskOut(name="point-reach", family="toy", expert_return=expert_mean_return("point-reach")))
    return out
