# clutch_twin — the README's two commands: `make demo` and `make test`.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
DEMO_OUT ?= bags/demo

.PHONY: demo test setup bench clean

$(STAMP): requirements.txt requirements-core.txt setup.py
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -r requirements.txt
	$(PY) -m pip install -q --no-deps -e .
	touch $(STAMP)

setup: $(STAMP)

## make demo: set up, run the HM1 -> HM2 power shift in-process into bags/demo/, print the summary,
##            draw bags/demo/plot.png and print its path
demo: $(STAMP)
	$(VENV)/bin/clutch-twin run --config config/hmcvt.yaml --program config/programs/hm1_to_hm2.yaml --out $(DEMO_OUT) --force --plot

## make test: set up and run the test suite (localhost-only DDS, own domain ids)
test: $(STAMP)
	ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST $(PY) -m pytest test -q -p no:cacheprovider

bench: $(STAMP)
	for b in benchmarks/*.py; do echo "== $$b"; $(PY) $$b || exit 1; done

clean:
	rm -rf $(VENV) build *.egg-info
