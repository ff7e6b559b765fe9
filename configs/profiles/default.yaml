# default: what `gen2real run OBJECT` uses on a laptop CPU. The base values are the defaults.
{}
