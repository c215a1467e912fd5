// Main-thread EXR decoder: the page's import map resolves three and its addons.
import { EXRLoader } from 'three/addons/loaders/EXRLoader.js';
import { FloatType } from 'three';
import { makeDecoder } from './exr.js';

export const decodeExr = makeDecoder(EXRLoader, FloatType);
