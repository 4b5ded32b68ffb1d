import atexit
import os
import shutil
import tempfile

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")
# bundle signing keys of the test session: never the user's default key directory
os.environ["EOMARL_KEY_DIR"] = tempfile.mkdtemp(prefix="eomarl-test-keys-")
atexit.register(shutil.rmtree, os.environ["EOMARL_KEY_DIR"], True)
from ground.bundle_signing import generate_keypair  # noqa: E402

generate_keypair(os.environ["EOMARL_KEY_DIR"])  # the session's default key: every export signs with it
