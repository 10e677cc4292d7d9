"""What every subcommand's parser shares."""


def add_debug(parser):
    """The --debug flag every command takes: on an error, the traceback instead of one line."""
    parser.add_argument("--debug", action="store_true",
                        help="on an error, show the Python traceback (default: the message only)")
