# par4 developer commands. Every target sets the workspace up first when needed (tools/bootstrap.sh
# is idempotent and takes ~1 s when nothing changed).
.PHONY: setup test lint format bench demo clean

RUN := tools/run

setup:
	@bash tools/bootstrap.sh

test:
	@PAR4_BROWSER=1 bash tools/bootstrap.sh  # setup + Debian's chromium (the report's browser test)
	@$(RUN) python -m pytest test

lint: setup
	@$(RUN) ruff check .
	@$(RUN) ruff format --check .
	@$(RUN) mypy  # the ROS-free packages ([tool.mypy] in pyproject.toml)

format: setup
	@$(RUN) ruff format .
	@$(RUN) ruff check --fix .

bench: setup
	@set -e; for b in bench/bench_*.py; do echo "== $$b"; $(RUN) python $$b; done

demo: setup
	@$(RUN) python -m par4_planner.tools.demo

clean:
	rm -rf build install log bench/results
