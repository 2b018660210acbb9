"""
Reading the YAML a user gives (plant files, run files): bounded, strict, one line if bad.

PyYAML's safe loader builds shared objects for aliases, so a few hundred bytes of nested
aliases (the "billion laughs") stand for billions of values, and whatever walks the result
(a check, a copy, a message) runs out of time and memory.  :func:`load_yaml` composes the
document first and refuses it before anything is built when the document, with every alias
expanded, has more than :data:`MAX_NODES` values or is nested deeper than :data:`MAX_DEPTH`.
A mapping that gives one key twice is refused too (YAML leaves it to the reader, and PyYAML
keeps the last: a silent choice), and so is a merge key ``<<`` (its keys are overridden by the
mapping's own without a word).
"""

import yaml
from yaml.constructor import ConstructorError
from yaml.nodes import MappingNode, SequenceNode

__all__ = ['load_yaml', 'MAX_DEPTH', 'MAX_NODES', 'YamlRefused']

#: values a document may stand for, aliases expanded (a plant or run file has a few hundred)
MAX_NODES = 100_000
#: nesting a document may have
MAX_DEPTH = 64


class YamlRefused(ValueError):
    """The text is not YAML, or YAML this tool does not read; the message is one line."""


class _StrictLoader(yaml.SafeLoader):
    """The safe loader, refusing a key given twice in one mapping."""

    def construct_mapping(self, node, deep=False):
        if isinstance(node, MappingNode):
            seen = set()
            for key_node, _ in node.value:
                if key_node.tag == 'tag:yaml.org,2002:merge':
                    raise YamlRefused(f'a merge key (<<) at line {key_node.start_mark.line + 1}: '
                                      'not read in the files of this tool (its keys would '
                                      'override silently); give each key itself')
                key = self.construct_object(key_node, deep=True)
                try:
                    dup = key in seen
                except TypeError:            # an unhashable key: the base class says so
                    break
                if dup:
                    raise ConstructorError(None, None, f'the key {key!r} is given twice',
                                           key_node.start_mark)
                seen.add(key)
        return super().construct_mapping(node, deep=deep)


def _expanded_size(root):
    """Return the number of values ``root`` stands for, aliases expanded (bounded)."""
    memo = {}
    # iterative post-order walk: a deep document must not exhaust Python's recursion
    stack = [(root, 0, False)]
    while stack:
        node, depth, done = stack.pop()
        if id(node) in memo and not done:
            continue
        if depth > MAX_DEPTH:
            raise YamlRefused(f'nested deeper than {MAX_DEPTH} levels')
        if isinstance(node, SequenceNode):
            kids = node.value
        elif isinstance(node, MappingNode):
            kids = [n for pair in node.value for n in pair]
        else:
            memo[id(node)] = 1
            continue
        if done:
            total = 1 + sum(memo[id(k)] for k in kids)
            memo[id(node)] = total
            if total > MAX_NODES:
                raise YamlRefused(f'stands for more than {MAX_NODES} values (aliases '
                                  'expanded); not a document of this tool')
            continue
        memo.pop(id(node), None)
        stack.append((node, depth, True))
        stack.extend((k, depth + 1, False) for k in kids if id(k) not in memo)
    return memo[id(root)]


def load_yaml(text):
    """
    Return the object of the YAML document ``text``.

    Raises
    ------
    YamlRefused
        Not YAML (the line of the problem named), a key given twice, more than
        :data:`MAX_NODES` values with aliases expanded, or deeper than :data:`MAX_DEPTH`.

    """
    loader = _StrictLoader(text)
    try:
        try:
            node = loader.get_single_node()
        except RecursionError:
            raise YamlRefused(f'nested deeper than {MAX_DEPTH} levels') from None
        if node is None:
            return None
        _expanded_size(node)
        return loader.construct_document(node)
    except yaml.YAMLError as e:
        mark = getattr(e, 'problem_mark', None) or getattr(e, 'context_mark', None)
        where = f' at line {mark.line + 1}' if mark is not None else ''
        problem = ' '.join(str(getattr(e, 'problem', None) or e).split())[:200]
        if problem.endswith('is given twice'):
            raise YamlRefused(f'{problem}{where}') from None
        raise YamlRefused(f'not valid YAML ({problem}{where})') from None
    finally:
        loader.dispose()
