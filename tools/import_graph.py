#!/usr/bin/env python3
"""The project's import graph, read from the source (every ``import``, function-level ones too).

    tools/import_graph.py              print the package graph as a Mermaid block
    tools/import_graph.py --modules    print each module's project imports
    tools/import_graph.py --check F    exit 1 unless F contains the current Mermaid block
                                       and no module takes part in an import cycle

docs/ARCHITECTURE.md shows the block this prints; test/test_architecture.py checks both facts.
"""
import argparse
import ast
import pathlib
import sys

ROOT = pathlib.Path(__file__).resolve().parent.parent
PREFIX = 'skillblend_'


def project_modules(root=ROOT):
    """``{dotted module name: path}`` of every module in the ament packages' Python packages."""
    modules = {}
    for init in sorted(root.glob(f'{PREFIX}*/{PREFIX}*/__init__.py')):
        package_dir = init.parent
        for path in sorted(package_dir.rglob('*.py')):
            parts = path.relative_to(package_dir.parent).with_suffix('').parts
            name = '.'.join(parts[:-1] if parts[-1] == '__init__' else parts)
            modules[name] = path
    return modules


def module_imports(modules):
    """``{module: set of project modules it imports}``, anywhere in the file."""
    graph = {}
    for name, path in modules.items():
        targets = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                # `from pkg import mod` imports pkg.mod when that is a module, else pkg itself
                names = [f'{node.module}.{a.name}' if f'{node.module}.{a.name}' in modules else node.module
                         for a in node.names]
            else:
                continue
            targets.update(n for n in names if n in modules and n != name)
        graph[name] = targets
    return graph


def find_cycle(graph):
    """One import cycle as a list of modules (first == last), or None."""
    state, stack = {}, []

    def visit(node):
        state[node] = 'open'
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 'open':
                return stack[stack.index(nxt):] + [nxt]
            if nxt not in state:
                found = visit(nxt)
                if found:
                    return found
        stack.pop()
        state[node] = 'done'
        return None

    for node in sorted(graph):
        if node not in state:
            found = visit(node)
            if found:
                return found
    return None


def package_graph(graph):
    """``{package: set of other project packages it imports}`` (skillblend_msgs from the messages used)."""
    packages = {}
    for module, targets in graph.items():
        package = module.split('.')[0]
        packages.setdefault(package, set()).update(t.split('.')[0] for t in targets)
    for module, path in project_modules().items():
        if 'skillblend_msgs' in path.read_text():
            packages.setdefault(module.split('.')[0], set()).add('skillblend_msgs')
    packages.setdefault('skillblend_msgs', set())
    return {p: sorted(t - {p}) for p, t in sorted(packages.items())}


def mermaid(packages):
    """The package graph as a Mermaid ``flowchart`` block (an arrow points to what is imported)."""
    lines = ['```mermaid', 'flowchart BT']
    for package, targets in packages.items():
        for target in targets:
            lines.append(f'    {package} --> {target}')
    lines.append('```')
    return '\n'.join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--modules', action='store_true')
    parser.add_argument('--check', type=pathlib.Path)
    args = parser.parse_args(argv)
    graph = module_imports(project_modules())
    block = mermaid(package_graph(graph))
    if args.modules:
        for module, targets in sorted(graph.items()):
            print(f'{module}: {", ".join(sorted(targets))}')
        return 0
    if args.check:
        cycle = find_cycle(graph)
        problems = []
        if cycle:
            problems.append('import cycle: ' + ' -> '.join(cycle))
        if block not in args.check.read_text():
            problems.append(f'{args.check} does not show the current package graph; it is:\n{block}')
        print('\n'.join(problems) or 'ok')
        return 1 if problems else 0
    print(block)
    return 0


if __name__ == '__main__':
    sys.exit(main())
