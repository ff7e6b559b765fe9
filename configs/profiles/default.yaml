# default: what `gen2real run OBJECT` uses on a laptop CPU: the schema's defaults
# (gen2real/config/schema.py; `gen2real config` prints them with each key's description).
{}
