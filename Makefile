# The two commands of the README. Both install what they need first (scripts/setup.sh).
.PHONY: run test lint setup

run:
	scripts/setup.sh
	.venv/bin/ailp serve

test:
	scripts/setup.sh dev
	.venv/bin/ruff check .
	.venv/bin/ruff format --check .
	.venv/bin/mypy
	MUJOCO_GL=egl .venv/bin/pytest -q tests
