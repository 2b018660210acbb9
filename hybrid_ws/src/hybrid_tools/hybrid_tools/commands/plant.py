"""Plant commands: ``plant show`` (a preset, or a plant file, as the YAML document it is)."""

from ..plantfile import document_yaml, load_plant

__all__ = ['register']


def cmd_plant_show(args):
    """Print a plant as the YAML document ``--plant FILE`` accepts (round trip)."""
    print(document_yaml(load_plant(args.name, option='plant show')), end='')
    return 0


def register(sub):
    """Add ``plant show`` to the subparsers ``sub``."""
    p = sub.add_parser('plant', help='plant documents: show a preset as the YAML it is')
    psub = p.add_subparsers(dest='plant_cmd', parser_class=type(p), metavar='{show}')
    psub.required = True
    s = psub.add_parser('show', help='print a preset (or a plant file, checked) as the YAML '
                        'document --plant FILE accepts')
    s.add_argument('name', metavar='NAME|FILE', help='a preset name or the path of a plant file')
    s.set_defaults(func=cmd_plant_show)
