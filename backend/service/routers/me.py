"""The caller's identity, and what a run can be created with: tasks and methods."""

from __future__ import annotations

from fastapi import APIRouter

from backend.demos import expert_mean_return
from backend.envs.goals import goal_of
from backend.envs.metaworld_env import METAWORLD_TASKS
from backend.learner.algorithms import ALGORITHMS
from backend.learner.config import RunConfig
from backend.learner.config_schema import leaf_fields
from backend.service.deps import CallerDep, SessionDep, visible_run_ids
from backend.service.errors import ERROR_RESPONSES
from backend.service.schemas import TOP_LEVEL_OF, MeOut, MethodOut, MethodsOut, TaskOut, setting_out

router = APIRouter(tags=["me"], responses=ERROR_RESPONSES)


@router.get("/me", summary="Who this token belongs to, and which runs it may teach")
def me(session: SessionDep, caller: CallerDep) -> MeOut:
    u = caller.user
    return MeOut(id=u.id, name=u.name, role=u.role, run_ids=visible_run_ids(session, caller))


@router.get("/tasks", summary="Tasks with a scripted expert (any Gymnasium id is accepted too)")
def tasks(caller: CallerDep) -> list[TaskOut]:
    out = [TaskOut(name=t, family="metaworld", expert_return=expert_mean_return(t), goal=goal_of(t))
           for t in METAWORLD_TASKS]  # fmt: skip
    out.append(TaskOut(name="point-reach", family="toy", expert_return=expert_mean_return("point-reach"),
                       goal=goal_of("point-reach")))  # fmt: skip
    return out


@router.get("/methods", summary="The learning methods, each with its own settings (defaults, ranges, help)")
def methods(caller: CallerDep) -> MethodsOut:
    fields = leaf_fields(RunConfig)
    common = [setting_out(f) for f in fields if f.path in TOP_LEVEL_OF]
    out = []
    for cls in ALGORITHMS.values():
        i = cls.info
        own = [setting_out(f) for f in fields if f.section in i.sections and f.path not in TOP_LEVEL_OF]
        out.append(
            MethodOut(
                name=i.method,
                label=i.label,
                summary=i.summary,
                uses_demonstrations=i.uses_demonstrations,
                uses_preferences=i.uses_preferences,
                entropy_pretraining=i.entropy_pretraining,
                sections=list(i.sections),
                settings=own,
            )
        )
    return MethodsOut(common=common, methods=out)
