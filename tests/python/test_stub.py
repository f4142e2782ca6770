"""The type stub (_avatarposer.pyi beside the module) covers the module: every public name, every
class's public methods and properties, with the module's parameter names; everything public has a
docstring; the package exports the module's names; `import avatarposer` does not import torch."""

import ast
import inspect
import os
import re
import subprocess
import sys
import unittest

import avatarposer
from avatarposer import _avatarposer as mod


def public(names):
    return {n for n in names if not n.startswith("_")}


def runtime_params(f):
    """Parameter names of a pybind11 function from its signature line (without self)."""
    first = (f.__doc__ or "").splitlines()[0] if f.__doc__ else ""
    return [p for p in re.findall(r"(?:\(|, )(\w+):", first) if p != "self"]


class StubTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        path = os.path.join(os.path.dirname(mod.__file__), "_avatarposer.pyi")
        with open(path) as f:
            cls.stub = ast.parse(f.read())
        cls.top = {}
        for node in cls.stub.body:
            if isinstance(node, (ast.FunctionDef, ast.ClassDef)):
                cls.top[node.name] = node
            elif isinstance(node, ast.AnnAssign):
                cls.top[node.target.id] = node
            elif isinstance(node, ast.Assign):
                cls.top[node.targets[0].id] = node

    def test_every_public_name_is_in_the_stub_and_back(self):
        self.assertEqual(public(dir(mod)) - {"annotations"}, public(self.top))

    def test_classes_and_parameters(self):
        for name in public(dir(mod)):
            obj = getattr(mod, name)
            node = self.top[name]
            if inspect.isclass(obj) and not issubclass(obj, BaseException):
                self.assertIsInstance(node, ast.ClassDef, name)
                methods = {n.name: n for n in node.body if isinstance(n, ast.FunctionDef)}
                wanted = public(vars(obj)) | ({"__init__", "__len__"} & set(vars(obj)))
                self.assertEqual(wanted, public(methods) | ({"__init__", "__len__"} & set(methods)), name)
                for m in wanted:
                    attr = getattr(obj, m)
                    self.assertTrue(attr.__doc__, f"{name}.{m} has no docstring")
                    if isinstance(attr, property):
                        continue
                    stub_args = [a.arg for a in methods[m].args.args if a.arg != "self"]
                    self.assertEqual(runtime_params(attr), stub_args, f"{name}.{m}")
            elif callable(obj) and not inspect.isclass(obj):
                self.assertIsInstance(node, ast.FunctionDef, name)
                self.assertEqual(runtime_params(obj), [a.arg for a in node.args.args], name)
            self.assertTrue(obj.__doc__, f"{name} has no docstring")

    def test_package_exports_the_module(self):
        self.assertEqual(set(avatarposer.__all__), public(dir(mod)) - {"annotations"})
        for name in avatarposer.__all__:
            self.assertIs(getattr(avatarposer, name), getattr(mod, name))
        self.assertTrue(avatarposer.__doc__)

    def test_import_does_not_import_torch(self):
        code = "import sys, avatarposer; print('torch' in sys.modules, 'onnx' in sys.modules)"
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
        self.assertEqual(out.stdout.split(), ["False", "False"])


if __name__ == "__main__":
    unittest.main()
