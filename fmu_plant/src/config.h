/* Identity of the HovercraftPlant FMU: the one place the model identifier and the
 * instantiation token are written. fmu_plant/model_description.py reads this file to write
 * both model descriptions, so the C code and the XML can never disagree. Change the token
 * whenever the variable table in variables.h changes. */
#ifndef ACV_CONFIG_H
#define ACV_CONFIG_H

#define MODEL_IDENTIFIER "HovercraftPlant"
#define INSTANTIATION_TOKEN "{b5ec8537-1452-4e61-9df8-5b8e55e5fb50}"
#define MODEL_VERSION "1.0.0"

#endif
