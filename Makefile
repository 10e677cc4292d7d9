PYTHON ?= python3

.PHONY: derive test test-fast check-appendix bench install clean

derive:        ## regenerate generated/ from derive/ and templates/
	$(PYTHON) -m ccdyn_derive

test:          ## the whole test suite, slow tier included, on every core (what CI runs)
	$(PYTHON) -m pytest -q -n auto --dist loadgroup

test-fast:     ## the edit-test loop: the suite without the slow tier
	$(PYTHON) -m pytest -q -n auto --dist loadgroup -m "not slow"

check-appendix:  ## compare the paper's printed Appendix with the derived Q_v
	$(PYTHON) -m ccdyn_gen check-appendix

bench:         ## benchmarks: C from C, C through Python, NumPy, quadrature baseline
	$(PYTHON) -m ccdyn_gen bench

install:
	$(PYTHON) -m pip install -e ".[dev]"

clean:
	rm -rf build dist *.egg-info .pytest_cache out
