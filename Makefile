# engraver_ros: one set-up path for everyone. Needs only python3 (with venv) and make.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
SOURCES := setup.py setup.cfg package.xml requirements.txt $(wildcard config/*.yaml config/*.xml config/programs/*.ngc config/sweeps/*.yaml \
             config/foxglove/*.json) \
           $(shell find engraver_ros -name '*.py' 2>/dev/null)

.PHONY: install test run bench paper lint msgtypes clean

## install: create .venv and install the pinned dependencies and this package
install: $(STAMP)

# uv installs the pinned wheels (the same pins pip would take, fetched and unpacked in
# parallel); pip installs the checkout's package, which uv would take from its cache
# unchanged while setup.py is unchanged.
UV_VERSION := 0.13.8
# compileall: the bytecode of the dependencies and of the checkout, whose package the
# nodes started from here import (with PYTHONDONTWRITEBYTECODE set, every process would
# compile each module again). The dependencies' on every core at once, while pip installs
# the package; not what no process here imports (NO_BYTECODE: their test suites, pip,
# setuptools, the parts of them that neither the package nor pytest reach; a module
# imported all the same is compiled as it is imported; docs/testing.md, "Time").
NO_BYTECODE := /(tests?|pip|setuptools|engraver_ros|tzdata)/|/fontTools/(?!misc/)\w+/|/mpl_toolkits/(axisartist|axes_grid1)/|/pygments/lexers/(?!(__init__|_mapping|diff|python)\.py$$)|/dask/(dataframe|array)/|/numba/cuda/|/numpy/(distutils|f2py)/|/fsspec/implementations/|/hypothesis/extra/|/matplotlib/testing/|/distributed/dashboard/
$(STAMP): $(SOURCES)
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check uv==$(UV_VERSION)
	$(BIN)/uv pip install --quiet --python $(BIN)/python -r requirements.txt
	rm -rf build/lib  # setuptools' copy of the package: a module moved or removed would stay installed
	$(BIN)/python -m compileall -q -j 0 -x '$(NO_BYTECODE)' $(VENV)/lib & deps=$$!; \
	  $(BIN)/python -m pip install --quiet --disable-pip-version-check --no-compile --no-deps \
	    --no-build-isolation . && wait $$deps
	$(BIN)/python -m compileall -q -j 0 $(VENV)/lib/python*/site-packages/engraver_ros engraver_ros
	touch $(STAMP)

## test: the whole test suite (what CI runs): every test but those marked alone on
## TEST_WORKERS processes (a file per worker), then those alone (from the files that mark any)
# One more worker than the two cores: a graph test waits (discovery, the stop's
# acknowledgements, wall-clock runs) while another computes (docs/testing.md, "Time").
TEST_WORKERS ?= 3
# The plugins named, not found through their entry points: an entry point marks its whole
# distribution for assertion rewriting (every engraver_ros and hypothesis module, rewritten
# from source in each worker); named, only the plugin module itself is (docs/testing.md).
PYTEST := $(BIN)/python -m pytest -q -p no:cacheprovider --disable-plugin-autoload \
          -p xdist.plugin -p _hypothesis_pytestplugin -p engraver_ros.testing
# --no-loadscope-reorder: the files go out in test/conftest.py's order (the long ones first),
# not sorted by their number of tests, which left a long file to start last.
test: install
	$(PYTEST) -n $(TEST_WORKERS) --dist loadfile --no-loadscope-reorder -m 'not alone' test
	$(PYTEST) -m alone $$(grep -rl --include='test_*.py' 'mark\.alone' test)

## run: the main job: the paper's circle, computed torque, 7 s, lockstep through the six
## nodes, recorded to a bag under bags/
run: install
	$(BIN)/engraver bringup --scenario paper_simulation.yaml --params-file computed_torque.yaml

## bench: benchmark figures of the numerical core and of the node graph (not a test)
bench: install
	$(BIN)/engraver bench --graph

## paper: the paper's study through the node graph -> docs/results.md (about 6 min)
paper: install
	$(BIN)/engraver study paper

## lint: ruff and mypy
lint: install
	$(BIN)/uv pip install --quiet --python $(BIN)/python -r requirements-dev.txt
	$(BIN)/ruff check engraver_ros test examples
	$(BIN)/mypy engraver_ros

## msgtypes: write engraver_ros/msgtypes.py again, the graph's message types as rosbags'
## code generator writes them from its Jazzy store (after a change of the graph's topics
## or of rosbags)
msgtypes: install
	$(BIN)/python -c 'from engraver_ros.contract import msgtypes_source; \
	  from engraver_ros.nodes.topics import TOPIC_TYPES; \
	  print(msgtypes_source(TOPIC_TYPES.values()), end="")' > engraver_ros/msgtypes.py.new
	mv engraver_ros/msgtypes.py.new engraver_ros/msgtypes.py

clean:
	rm -rf $(VENV) build *.egg-info
